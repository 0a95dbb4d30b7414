# Shared Dense DAN (paper Table 2): shared dense layers + LSTM, then a hidden layer per
# head (more layers than Separate Dense, as the paper says). 81 units, 3 dense layers:
# 89,627 parameters on 20 bands (the paper's: 89,858).
agent: dense-shared
net: {channels: 81, layers: 3}
q_targets: all   # rfdan's all-action targets: the rule its figures were measured with
