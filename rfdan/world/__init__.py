"""The world (paper section 3.1, Table 1): specs, the simulator, metrics, stored episodes.

numpy and numba only, no torch. Reading order: ``spec.py``, ``spec_file.py``,
``backend.py``, ``streams.py``, ``sim.py``, ``nonstationary.py``, ``multiclass.py``,
``metrics.py``, ``observation.py``, ``pool.py``, ``sources.py``, ``store.py``,
``episode_set.py``.
"""
