"""Controllers by name: what ``--controller`` and ``--looks`` accept.

Not a paper concept: the one place that maps a name (``random``, ``scan``,
``scan-and-dwell``, ``expert``), a trained ``model.pt``, an agent of rfdan's zoo
(``zoo:NAME``) or an outside policy (an SB3
``MODEL.zip``, a ``MODULE:NAME`` callable) to a controller, so the CLI, the
experiment commands and the benchmarks build controllers the same way. The estimating
controllers (section 4.1) are built with the spec they *assume*; no controller is ever
handed the spec it is evaluated on (``rfdan/control/rollout.py``).
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rfdan.control.controllers import BorrowedLooks, Controller, RandomController, ScanController
from rfdan.control.expert import ExpertController, ScanAndDwellController
from rfdan.errors import RfdanError
from rfdan.world.spec import Spec

HAND_CODED = {"random": RandomController, "scan": ScanController}
ESTIMATING = {"scan-and-dwell": ScanAndDwellController, "expert": ExpertController}


def controller_names() -> list[str]:
    return [*HAND_CODED, *ESTIMATING]


def make_controllers(names: Sequence[str], assume_spec: Spec | None = None,
                     option: str = "--looks") -> list[Controller]:
    """Several controllers by name, in order (a reconstructor's ``looks``)."""
    return [make_controller(name, assume_spec, option=option) for name in names]


def make_controller(name: str, assume_spec: Spec | None = None, looks: str | None = None,
                    option: str = "--controller", backend: str = "numba",
                    vecnormalize: str | None = None) -> Controller:
    """A controller by name; unknown names raise :class:`RfdanError`.

    ``assume_spec`` is the spec the estimating controllers (Scan-and-Dwell, Expert) assume;
    they need one (the CLI passes ``--assume-spec``, or ``--spec`` when it is not given). A
    path to a ``model.pt`` loads a trained DAN agent, ``zoo:NAME`` one shipped with rfdan, a ``MODEL.zip`` a stable-baselines3
    model and ``MODULE:NAME`` a callable policy (``rfdan/envs/external.py``). ``looks`` names a second controller
    whose looks replace the first one's (:class:`~rfdan.control.controllers.BorrowedLooks`, a
    diagnostic). ``backend`` picks the estimators' numba kernels or their numpy twins.
    ``vecnormalize`` names an SB3 model's ``VecNormalize`` statistics (else they are looked
    for beside the model, ``rfdan/envs/external.py``).
    """
    if vecnormalize is not None and not name.endswith(".zip"):
        raise RfdanError(f"--vecnormalize: is for a stable-baselines3 MODEL.zip, and "
                         f"{option} is {name!r}")
    if looks is not None:
        return BorrowedLooks(make_controller(looks, assume_spec, option="--looks", backend=backend),
                             make_controller(name, assume_spec, option=option, backend=backend))
    if name in HAND_CODED:
        return HAND_CODED[name]()
    if name in ESTIMATING:
        if assume_spec is None:
            raise RfdanError(f"{option}: {name} estimates the signals' parameters and needs "
                             "the spec it assumes (--assume-spec)")
        return ESTIMATING[name](assume_spec, backend)
    from rfdan.dan.zoo import PREFIX, zoo_path  # no torch: the zoo's index only
    if name.startswith(PREFIX):  # a trained agent shipped with rfdan
        from rfdan.dan.agent import load_agent
        return load_agent(zoo_path(name))
    if name.endswith(".zip"):
        from rfdan.envs.external import load_sb3
        return load_sb3(name, vecnormalize)
    if ":" in name and not Path(name).exists():
        from rfdan.envs.external import load_callable
        return load_callable(name, option)
    if name.endswith(".pt") or Path(name).is_file():
        from rfdan.dan.agent import load_agent  # torch loads only when a trained agent is asked for
        return load_agent(name)
    raise RfdanError(f"{option}: unknown controller {name!r} "
                     f"(choose from {', '.join(controller_names())}, a trained model.pt, zoo:NAME, "
                     "a stable-baselines3 MODEL.zip or a MODULE:NAME policy)")
