# InfoMax-DAN with the M and Q warm-ups (opt-in, not the paper's; docs/dan.md): the expert
# looks at the first 3,200 episodes while M and P alone learn (8 a step), and at 3,200
# more while the whole DAN learns; then InfoMax-DAN learns as infomax.yaml does. The
# InfoMax setting that learned most in the first five minutes on A
# (docs/notebook/learning-per-cpu-minute.md, "Trial: the Q warm-up for InfoMax-DAN"); the
# expert's looks are spec knowledge the paper's DAN does not have. The binary world only.
agent: infomax
m_warmup_episodes: 3200
m_warmup_batch: 8
q_warmup_episodes: 3200
