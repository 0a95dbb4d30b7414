# Predictive-DAN (paper section 3.2.1): ConvLSTM-DAN with a P head predicting the next
# state; Q's reward adds infogain_weight * mean(|P_t - M_{t+1}|).
agent: predictive
reward: in_iou
infogain_weight: 10.0
