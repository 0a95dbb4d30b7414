# ConvLSTM-DAN with the paper's Q rule (section 3.2): one-step DQN on the action taken
# (rfdan/dqn.py), instead of rfdan's default regression on every action's counterfactual
# target (q_targets: all, rfdan/counterfactual.py). Everything else as convlstm.yaml.
agent: convlstm
reward: in_iou
q_targets: taken
