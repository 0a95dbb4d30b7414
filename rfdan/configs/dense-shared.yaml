# Shared Dense DAN (paper Table 3): the original DAN's dense layers + LSTM, shared by M and Q.
agent: dense-shared
channels: 64
