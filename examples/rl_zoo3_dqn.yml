# rl-zoo3 hyperparameters for rfdan's environment: examples/sb3_dqn.py's DQN settings, in
# rl-zoo3's format. rl-zoo3 is not among rfdan's extras (not installable where rfdan is
# tested); tests/envs/test_examples.py holds these keys to DQN's own arguments.
#
#   python -m rl_zoo3.train --algo dqn --env rfdan/SpectrumMonitor-v0 \
#       --gym-packages rfdan.envs --conf-file examples/rl_zoo3_dqn.yml --seed 0
rfdan/SpectrumMonitor-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 5e-4
  buffer_size: 100000
  learning_starts: 2000
  batch_size: 128
  gamma: 0.9
  train_freq: 8
  gradient_steps: 2
  target_update_interval: 2000
  exploration_fraction: 0.3
  exploration_final_eps: 0.02
  policy_kwargs: "dict(net_arch=[128, 128])"
