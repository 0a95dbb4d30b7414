# Separate Dense DAN (paper Table 3): separate M-net and Q-net, each dense layers + LSTM.
agent: dense-separate
channels: 64
