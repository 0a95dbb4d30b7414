# ConvLSTM-DAN (paper section 3.2.1): shared ConvLSTM trunk, M head, dueling Q head, and
# the paper's Q rule (one-step DQN on the action taken, the trainer's default).
# Keys not named here take the defaults of rfdan/config.py (TrainConfig).
agent: convlstm
reward: in_iou
