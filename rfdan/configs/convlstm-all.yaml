# ConvLSTM-DAN with rfdan's Q rule: regression on every action's counterfactual target
# (rfdan/dan/counterfactual.py), the trainer's default until 2026-12-18, instead of the
# paper's one-step DQN on the action taken (q_targets: taken, rfdan/dan/dqn.py).
# Everything else as convlstm.yaml.
agent: convlstm
reward: in_iou
q_targets: all
