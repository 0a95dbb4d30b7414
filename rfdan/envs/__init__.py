"""The task for agents from outside rfdan (paper section 3.1): the Gymnasium environment
(``spectrum_monitor.py``), the same on SB3's vector API (``sb3_vector.py``), and outside
policies as controllers (``external.py``).

Importing this package registers ``rfdan/SpectrumMonitor-v0`` with Gymnasium (extra
``[gym]``), so ``gymnasium.make("rfdan.envs:rfdan/SpectrumMonitor-v0")`` works from any
script. Without Gymnasium installed nothing is registered and ``rfdan.envs.external``
(an SB3 model or a callable as a controller) still imports.
"""
from typing import Any

try:
    import gymnasium  # noqa: F401
except ImportError:  # no [gym] extra: there is nothing to register with
    pass
else:
    from rfdan.envs.spectrum_monitor import (
        ENV_ID,
        SpectrumMonitor,
        SpectrumMonitorEnv,
        SpectrumMonitorVectorEnv,
        register,
    )
    register()
    __all__ = ["ENV_ID", "SpectrumMonitor", "SpectrumMonitorEnv", "SpectrumMonitorVectorEnv",
               "register", "sb3_vec_env"]


def sb3_vec_env(spec: Any = "A", n_envs: int = 8, seed: int | None = None, **env_kwargs: Any):
    """SB3's ``make_vec_env`` on the batched engine (``rfdan/envs/sb3_vector.py``; extra
    ``[sb3]``); imported here on first use, so that ``rfdan.envs`` does not import SB3."""
    from rfdan.envs.sb3_vector import sb3_vec_env as make
    return make(spec, n_envs, seed, **env_kwargs)
