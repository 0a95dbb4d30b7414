# The leaderboard's rows (docs/leaderboard.md, written by docs/make_leaderboard.py). Every
# controller is scored by one function on the same episodes: `rfdan eval --controller C
# --spec A --episodes 100 --seed 0 --json docs/leaderboard/scores/FILE`, the cumulative
# IoU of the report it makes (its own where it reports, the persistent state where it only
# looks). `controllers` lists one controller per seed; `made_by` is the command that
# trained it ({seed} stands for the seed); `id` names its result files.
spec: A
episodes: 100
seed: 0
rows:
  - name: random
    id: random
    kind: hand-coded
    report: persistent
    controllers: [random]
    made_by: "-"
  - name: scan
    id: scan
    kind: hand-coded
    report: persistent
    controllers: [scan]
    made_by: "-"
  - name: scan-and-dwell
    id: scan-and-dwell
    kind: hand-coded (knows spec A)
    report: its own (its estimator's)
    controllers: [scan-and-dwell]
    made_by: "-"
  - name: expert
    id: expert
    kind: hand-coded (knows spec A)
    report: its own (its estimator's)
    controllers: [expert]
    made_by: "-"
  - name: "ConvLSTM-DAN, 39k parameters (Table 2's Shared Conv.)"
    id: table2-convlstm-39k
    kind: rfdan DAN, rfdan's all-action Q rule, 40,000 episodes
    report: its own (M)
    controllers:
      - docs/reproduce-long/cells/table2/runs/A-convlstm-39k-seed0/model.pt
      - docs/reproduce-long/cells/table2/runs/A-convlstm-39k-seed1/model.pt
      - docs/reproduce-long/cells/table2/runs/A-convlstm-39k-seed2/model.pt
    made_by: "rfdan reproduce table2 --budget long --keep docs/reproduce-long"
  - name: zoo:A-convlstm
    id: zoo-a-convlstm
    kind: rfdan DAN, all-action Q rule, 40,000 episodes
    report: its own (M)
    controllers: [zoo:A-convlstm]
    made_by: "rfdan train --spec A --config convlstm --q-targets all --engine step --episodes 40000 --seed 0"
  - name: zoo:A-predictive
    id: zoo-a-predictive
    kind: rfdan DAN, all-action Q rule, 40,000 episodes
    report: its own (M)
    controllers: [zoo:A-predictive]
    made_by: "rfdan train --spec A --config predictive --q-targets all --engine step --episodes 40000 --seed 0"
  - name: zoo:A-infomax
    id: zoo-a-infomax
    kind: rfdan DAN (supervised), 40,000 episodes
    report: its own (M)
    controllers: [zoo:A-infomax]
    made_by: "rfdan train --spec A --config infomax --q-targets all --engine step --episodes 40000 --seed 0"
  - name: "Predictive-DAN, the paper's DQN (Figures 7-8's lab models)"
    id: fig78-lab-predictive
    kind: rfdan DAN, the paper's taken-action Q rule, 40,000 episodes
    report: its own (M)
    controllers:
      - docs/reproduce-long/cells/feedback/runs/lab-A-seed0/best.pt
      - docs/reproduce-long/cells/feedback/runs/lab-A-seed1/best.pt
      - docs/reproduce-long/cells/feedback/runs/lab-A-seed2/best.pt
    made_by: "rfdan reproduce fig7 fig8 --budget long --keep docs/reproduce-long"
  - name: SB3 DQN
    id: sb3-dqn
    kind: outside agent, 1,000,000 steps
    report: persistent
    controllers:
      - runs/leaderboard/sb3-dqn-A-seed0.zip
      - runs/leaderboard/sb3-dqn-A-seed1.zip
      - runs/leaderboard/sb3-dqn-A-seed2.zip
    made_by: "python examples/sb3_dqn.py --seed {seed} --out runs/leaderboard/sb3-dqn-A-seed{seed}.zip"
  - name: SB3 PPO, looking and reporting
    id: sb3-ppo-report
    kind: outside agent, 200,000 steps
    report: its own (flat action)
    controllers:
      - runs/leaderboard/sb3-ppo-report-A-seed0.zip
      - runs/leaderboard/sb3-ppo-report-A-seed1.zip
      - runs/leaderboard/sb3-ppo-report-A-seed2.zip
    made_by: "python examples/sb3_ppo_report.py --timesteps 200000 --seed {seed} --out runs/leaderboard/sb3-ppo-report-A-seed{seed}.zip"
notes:
  - "Not on the board: sb3-contrib's RecurrentPPO (its example takes about 1,300 s a seed at
    1,000,000 steps; docs/gym.md gives its three seeds, 0.380 ± 0.008, measured on an earlier
    host and commit, not rescored here; on 2026-12-25 two seeds side by side had not
    finished after 53 min of CPU each on this AVX2 host and were stopped), the zoo's agents of the stationary,
    non-stationary and multi-class worlds (other specs), and InfoMax-DAN on A with three
    seeds (only the zoo's one seed was trained on A; the three-seed Predictive-DAN row is
    the long grid's Figures 7-8 lab models, kept in docs/reproduce-long)."
  - "SB3 DQN, rerun on 2026-12-25 (this host: AVX2, no AVX-512), gave 0.373 / 0.363 / 0.389
    where docs/gym.md's runs (2026-12-14 and 12-20, run twice there with the same figures)
    gave 0.390 / 0.399 / 0.410. The cause is not established: the host's floating-point
    kernels or the packages since then; the environment and the scoring are unchanged (scan
    and random score to every digit as before)."
  - "SB3 PPO looking and reporting at 200,000 steps reports worse than the persistent state
    (below random, which reports the persistent state), but it learns: its learning curve
    (docs/gym.md) rises in every seed, from 0.094 / 0.106 / 0.092 at the start to the final
    0.136 / 0.161 / 0.180, and had not flattened. No verdict on what PPO reaches."
