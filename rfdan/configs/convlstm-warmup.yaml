# ConvLSTM-DAN with the M warm-up (opt-in, not the paper's; docs/dan.md): the first 9,600
# episodes are looked at by the expert controller (assuming the training spec) and train M
# alone (300 steps), then the DAN learns as convlstm.yaml does. The setting that learned
# most in the first five minutes on A (docs/notebook/learning-per-cpu-minute.md, "Trial: M warm-up"); the expert's
# looks are spec knowledge the paper's DAN does not have. The binary world only.
agent: convlstm
reward: in_iou
m_warmup_episodes: 9600
q_targets: all   # rfdan's all-action targets: the rule its figures were measured with
