"""The simulator's two backends: the jitted numba kernels, or their plain numpy twins.

Not a paper concept. Every kernel of the world (``sim.py``, ``nonstationary.py``,
``multiclass.py``) comes in both, chosen by name; tests hold the two equal draw for draw.
"""
from __future__ import annotations

BACKENDS = ("numba", "numpy")  # the jitted kernels, or their numpy twins


def check_backend(backend: str) -> str:
    """``backend`` if it names one; a misspelled backend is refused, never taken for numpy."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    return backend
