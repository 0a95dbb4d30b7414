# ConvLSTM-DAN (configs/convlstm.yaml) with 8 gradient steps per iteration (issue 48's
# replay-ratio candidates: docs/notebook/converged-dans.md).
agent: convlstm
reward: in_iou
updates_per_iteration: 8
