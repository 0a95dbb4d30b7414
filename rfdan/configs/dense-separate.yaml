# Separate Dense DAN (paper Table 2): separate M-net and Q-net, each dense layers + LSTM.
# 62 units, 2 dense layers: 82,935 parameters on 20 bands (the paper's: 82,216).
agent: dense-separate
net: {channels: 62, layers: 2}
q_targets: all   # rfdan's all-action targets: the rule its figures were measured with
