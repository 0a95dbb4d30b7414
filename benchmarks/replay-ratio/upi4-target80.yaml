# ConvLSTM-DAN with 4 gradient steps per iteration and the target network copied every
# 80 gradient steps (every 20 iterations, as today's 20 steps at 1 per iteration) (issue 48's
# replay-ratio candidates: docs/notebook/converged-dans.md).
agent: convlstm
reward: in_iou
updates_per_iteration: 4
target_update: 80
