"""Controllers and their evaluation (paper sections 3.1 and 4.1): the controller interface,
the hand-coded baselines, the elimination estimator and the expert, the act-observe-report
loop, the evaluation harness and the episode picture. No torch.

Reading order: ``controllers.py``, ``rollout.py``, ``evaluate.py``, ``elimination.py``,
``expert.py``, ``show.py``.
"""
