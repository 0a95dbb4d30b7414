"""What this machine can hold: memory and threads, checked before the work starts.

Not a paper concept. A size that cannot fit (a spec of a billion bands, a replay buffer of
a trillion episodes, a network of 10^8 channels) is refused before anything is allocated,
in one line with the size it would need and the memory available; a thread count beyond
the machine's cores (which only thrashes, or makes the OpenMP runtime fail to start its
threads) is refused in one line too.
"""
from __future__ import annotations

import math
import os

from rfdan.errors import RfdanError

GiB = 2 ** 30


def available_bytes() -> int:
    """Memory this process could still take: ``MemAvailable`` where Linux reports it, else
    the physical memory."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 2 ** 62  # unknown: do not refuse


def check_fits(nbytes: float, what: str) -> None:
    """Refuse, in one line, ``what`` needing ``nbytes`` when that exceeds the memory available."""
    have = available_bytes()
    if not math.isfinite(nbytes) or nbytes > have:
        raise RfdanError(f"{what} would need {_size(nbytes)}; this machine has "
                         f"{_size(have)} available")


def _size(nbytes: float) -> str:
    if not math.isfinite(nbytes):
        return "more memory than can be counted"
    return f"{nbytes / GiB:,.1f} GiB" if nbytes >= GiB / 10 else f"{nbytes / 2 ** 20:,.1f} MiB"


def max_threads() -> int:
    """The most threads a setting may ask for: the machine's cores."""
    return os.cpu_count() or 1


def check_threads(threads: int, where: str) -> int:
    if threads > max_threads():
        raise RfdanError(f"{where}: {threads} threads on a machine of {max_threads()} cores; "
                         "more threads than cores only slow torch and numba down")
    return threads


def check_network_fits(build, what: str, activations: int = 0,
                       least_parameters: float = 0.0) -> None:
    """Refuse a network that cannot be trained here, before any weight is allocated: it is
    built on torch's ``meta`` device (shapes only), and its weights, their gradients and
    Adam's two moments (4 copies) plus ``activations`` floats must fit. A lower bound of
    what training needs, so nothing that fits is refused. ``least_parameters``, a lower
    bound on the count from the settings alone, is checked first: a network of 10^12
    layers is refused before a meta build that would never end."""
    check_fits(4.0 * (4 * least_parameters + activations),
               f"{what} (at least {least_parameters:,.0f} parameters, {activations:,} "
               "activations a step)")
    import torch
    with torch.device("meta"):
        params = sum(p.numel() for p in build().parameters())
    check_fits(4.0 * (4 * params + activations),
               f"{what} ({params:,} parameters, {activations:,} activations a step)")
