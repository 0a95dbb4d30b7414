"""The task for agents from outside rfdan (paper section 3.1): the Gymnasium environment
(``spectrum_monitor.py``) and outside policies as controllers (``external.py``).

Importing this package registers ``rfdan/SpectrumMonitor-v0`` with Gymnasium (extra
``[gym]``), so ``gymnasium.make("rfdan.envs:rfdan/SpectrumMonitor-v0")`` works from any
script. Without Gymnasium installed nothing is registered and ``rfdan.envs.external``
(an SB3 model or a callable as a controller) still imports.
"""
try:
    import gymnasium  # noqa: F401
except ImportError:  # no [gym] extra: there is nothing to register with
    pass
else:
    from rfdan.envs.spectrum_monitor import (ENV_ID, SpectrumMonitor, SpectrumMonitorEnv,
                                             SpectrumMonitorVectorEnv, register)
    register()
    __all__ = ["ENV_ID", "SpectrumMonitor", "SpectrumMonitorEnv", "SpectrumMonitorVectorEnv",
               "register"]
