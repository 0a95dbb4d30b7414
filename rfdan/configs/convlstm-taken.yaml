# ConvLSTM-DAN with the paper's Q rule (section 3.2): one-step DQN on the action taken
# (rfdan/dan/dqn.py). Since 2026-12-18 the trainer's default too, so this is convlstm.yaml
# with the rule named; kept for the commands that name it. rfdan's all-action rule:
# convlstm-all.yaml.
agent: convlstm
reward: in_iou
q_targets: taken
