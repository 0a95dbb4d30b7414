# ConvLSTM-DAN sized to the paper's Table 2 count: 28 channels, 39,375 parameters (the
# paper's: 39,234). The default preset (convlstm.yaml, 24 channels, 29,051 parameters) is
# the one every other figure was measured with; docs/notebook/convlstm-on-A.md sets the two side by side.
agent: convlstm
reward: in_iou
net: {channels: 28}
q_targets: all   # rfdan's all-action targets: the rule its figures were measured with
