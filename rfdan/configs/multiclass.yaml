# ConvLSTM-DAN preset for the 100-band multi-class world (specs/multiclass.yaml).
# Learning there is bound by gradient steps per CPU second: small batches give more steps
# per second (docs/dan.md), and counterfactual targets for 16 random actions per target
# step instead of all 96 cost a sixth of the CPU.
agent: convlstm
reward: in_iou
counterfactual_actions: 16
batch_episodes: 8
learn_batch: 8
eval_every: 40
eval_episodes: 50
epsilon_decay_episodes: 2000
# Every figure of this world was measured at lr 0.002 (the trainer's earlier default);
# the default's 0.005 was measured on A, not here, so this preset keeps 0.002.
lr: 0.002
q_targets: all   # rfdan's all-action targets: the rule its figures were measured with
