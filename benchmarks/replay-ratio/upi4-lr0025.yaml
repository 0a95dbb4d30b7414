# ConvLSTM-DAN with 4 gradient steps per iteration at half the learning rate (issue 48's
# replay-ratio candidates: docs/notebook/converged-dans.md).
agent: convlstm
reward: in_iou
updates_per_iteration: 4
lr: 0.0025
