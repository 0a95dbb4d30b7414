"""Deep Anticipatory Networks (paper section 3.2): the networks, rewards, Q rules, the
learner and trainer, configs, checkpoints and the model zoo. torch.

Reading order: ``agents.py`` (what each agent name means), ``convlstm.py``, ``inputs.py``,
``networks.py``, ``rewards.py``, ``dqn.py``,
``counterfactual.py``, ``config.py``, ``curriculum.py``, ``replay.py``, ``learner.py``, ``checkpoint.py``,
``agent.py``, ``rundir.py``, ``train.py``, ``curves.py``, ``zoo.py``.
"""
