"""Environment specs: a YAML file that describes a population of RF environments.

Paper section 3.1 ("Environment Spec Details") and Table 1. A spec gives, for each
parameter of a signal pair, a fixed value or an integer range; every episode draws
its own values from these (see ``rfdan/sim.py``). The keys:

=================  ===========================================================
``number``         signal pairs per episode
``width``          bands spanned by a pair: 2 = two adjacent bands, 3 = one band
                   between the two members
``period``         steps per cycle of the pair's interaction
``duty_cycle``     steps the lower member transmits in each cycle; the upper one
                   transmits the rest, so once started exactly one member is on
``freq``           lowest band of the pair; ``rand`` = uniform over the placements
                   in which no two pairs share a band
``start``          first active step of the pair
``phase``          (extension) offset within the period at the start step;
                   default ``rand`` = uniform on 0..period-1
``bands``          spectrum size, default 20
``steps``          episode length, default 100
``receiver_bands`` (extension) adjacent bands the receiver sees per step, default 1
``p_miss``         (extension) probability the detector misses an active band
``p_false_alarm``  (extension) probability it reports an idle band as active
=================  ===========================================================

A scalar means fixed and ``[a, b]`` means uniform on the integers a..b inclusive, as
in the paper. Loading refuses anything else with a :class:`SpecError` whose message
is one line naming the file, the key and the problem.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

SHIPPED_DIR = Path(__file__).parent / "specs"

PAIR_KEYS = ("number", "width", "period", "duty_cycle", "freq", "start")
OPTIONAL_KEYS = {
    "name": None, "description": "", "bands": 20, "steps": 100, "phase": "rand",
    "receiver_bands": 1, "p_miss": 0.0, "p_false_alarm": 0.0,
}


class RfdanError(Exception):
    """An error caused by the user's input; the CLI prints it as one line, exit code 2."""


class SpecError(RfdanError, ValueError):
    """A spec file or spec dictionary that cannot describe an environment population."""


@dataclass(frozen=True)
class IntRange:
    """Integers ``lo..hi`` inclusive, drawn uniformly; ``lo == hi`` is a fixed value."""

    lo: int
    hi: int

    @property
    def fixed(self) -> bool:
        return self.lo == self.hi

    def values(self) -> range:
        return range(self.lo, self.hi + 1)

    def to_yaml(self) -> int | list[int]:
        return self.lo if self.fixed else [self.lo, self.hi]

    def __str__(self) -> str:
        return str(self.lo) if self.fixed else f"[{self.lo}, {self.hi}]"


@dataclass(frozen=True)
class Spec:
    """A validated environment spec. ``freq`` and ``phase`` are ``None`` for ``rand``."""

    name: str
    number: IntRange
    width: IntRange
    period: IntRange
    duty_cycle: IntRange
    freq: IntRange | None
    start: IntRange
    phase: IntRange | None = None
    bands: int = 20
    steps: int = 100
    receiver_bands: int = 1
    p_miss: float = 0.0
    p_false_alarm: float = 0.0
    description: str = ""
    source: str = dataclasses.field(default="<dict>", compare=False)

    @property
    def max_pairs(self) -> int:
        return self.number.hi

    @property
    def n_actions(self) -> int:
        """Actions are the lowest band of the receiver's window: 0..bands-receiver_bands."""
        return self.bands - self.receiver_bands + 1

    @property
    def noisy(self) -> bool:
        return self.p_miss > 0 or self.p_false_alarm > 0

    def to_dict(self) -> dict[str, Any]:
        """The spec as YAML-ready data; ``spec_from_dict(spec.to_dict())`` gives it back."""
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        out.update(bands=self.bands, steps=self.steps)
        for key in PAIR_KEYS + ("phase",):
            value = getattr(self, key)
            out[key] = "rand" if value is None else value.to_yaml()
        out.update(receiver_bands=self.receiver_bands, p_miss=self.p_miss,
                   p_false_alarm=self.p_false_alarm)
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    def describe(self) -> str:
        """A few readable lines on what the spec draws."""
        def show(r: IntRange | None) -> str:
            return "rand" if r is None else str(r)
        lines = [
            f"spec {self.name}: {self.bands} bands x {self.steps} steps, "
            f"{self.number} signal pair(s) per episode",
            f"  pair: width {self.width}, period {self.period}, duty cycle {self.duty_cycle}, "
            f"lowest band {show(self.freq)}, start {self.start}, phase {show(self.phase)}",
            f"  receiver: {self.receiver_bands} band(s) per step; detector "
            + ("ideal" if not self.noisy else
               f"p_miss {self.p_miss:g}, p_false_alarm {self.p_false_alarm:g}"),
        ]
        if self.description:
            lines.insert(1, f"  {self.description}")
        return "\n".join(lines)


def shipped_specs() -> list[str]:
    """Names of the specs that ship with rfdan (``specs/*.yaml``)."""
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.yaml"))


def resolve_spec_path(ref: str | Path) -> Path:
    """A path to a spec file, or the name of a shipped spec (``"B1"``), to a path."""
    path = Path(ref)
    if path.is_file():
        return path
    # A bare name ("B1", "B1.yaml") or "specs/B1.yaml" from outside the repository.
    if path.parent in (Path("."), Path("specs")):
        shipped = SHIPPED_DIR / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
        if shipped.is_file():
            return shipped
    raise SpecError(f"{ref}: no such spec file, and no shipped spec of that name "
                    f"(shipped: {', '.join(shipped_specs())})")


def load_spec(ref: str | Path) -> Spec:
    """Read and validate a spec file (a path, or the name of a shipped spec)."""
    path = resolve_spec_path(ref)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise SpecError(f"{path}: YAML syntax error{where}: {problem}") from None
    if data is None:
        raise SpecError(f"{path}: the file is empty")
    return spec_from_dict(data, source=str(path), default_name=path.stem)


def spec_from_dict(data: Any, source: str = "<dict>", default_name: str = "spec") -> Spec:
    """Validate a spec given as data (the parsed YAML); see the module docstring."""
    def fail(key: str, problem: str) -> SpecError:
        return SpecError(f"{source}: {key}: {problem}")

    if not isinstance(data, dict):
        raise SpecError(f"{source}: a spec must be a mapping of keys to values, "
                        f"got {type(data).__name__}")
    allowed = set(PAIR_KEYS) | set(OPTIONAL_KEYS)
    for key in data:
        if key not in allowed:
            raise fail(str(key), f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in PAIR_KEYS:
        if key not in data:
            raise fail(key, "missing (required: " + ", ".join(PAIR_KEYS) + ")")
    values = {**OPTIONAL_KEYS, **data}

    def integer(key: str, value: Any, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(key, f"must be an integer, got {value!r}")
        if value < minimum:
            raise fail(key, f"must be at least {minimum}, got {value}")
        return value

    def int_range(key: str, minimum: int, allow_rand: bool = False) -> IntRange | None:
        value = values[key]
        if allow_rand and value == "rand":
            return None
        if isinstance(value, list):
            if len(value) != 2:
                raise fail(key, f"a range is [lo, hi], got {value!r}")
            lo, hi = (integer(key, v, minimum) for v in value)
            if lo > hi:
                raise fail(key, f"range [{lo}, {hi}] has lo > hi")
            return IntRange(lo, hi)
        if isinstance(value, str) and not allow_rand:
            raise fail(key, f"must be an integer or [lo, hi], got {value!r}")
        if isinstance(value, str):
            raise fail(key, f"must be rand, an integer or [lo, hi], got {value!r}")
        v = integer(key, value, minimum)
        return IntRange(v, v)

    def probability(key: str) -> float:
        value = values[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail(key, f"must be a number, got {value!r}")
        if not 0.0 <= value < 1.0:
            raise fail(key, f"must be in [0, 1), got {value}")
        return float(value)

    name = values["name"] if values["name"] is not None else default_name
    if not isinstance(name, str) or not name:
        raise fail("name", f"must be a non-empty string, got {name!r}")
    description = values["description"]
    if not isinstance(description, str):
        raise fail("description", f"must be a string, got {description!r}")
    bands = integer("bands", values["bands"], 2)
    steps = integer("steps", values["steps"], 1)
    number = int_range("number", 0)
    width = int_range("width", 2)
    period = int_range("period", 2)
    duty = int_range("duty_cycle", 1)
    freq = int_range("freq", 0, allow_rand=True)
    start = int_range("start", 0)
    phase = int_range("phase", 0, allow_rand=True)
    receiver = integer("receiver_bands", values["receiver_bands"], 1)

    if width.hi > bands:
        raise fail("width", f"a pair of width {width.hi} does not fit in {bands} bands")
    if duty.hi >= period.lo:
        raise fail("duty_cycle", f"{duty.hi} is not below period {period.lo} "
                                 "(every allowed pair needs duty_cycle < period)")
    if number.hi * width.hi > bands:
        raise fail("number", f"{number.hi} pairs of width {width.hi} cannot be placed in "
                             f"{bands} bands without sharing a band")
    if freq is not None:
        if number.hi > 1:
            raise fail("freq", "a fixed band or band range needs number: 1 "
                               "(several pairs would share it); use rand")
        if freq.hi + width.hi > bands:
            raise fail("freq", f"a pair of width {width.hi} at band {freq.hi} "
                               f"runs past the last band ({bands - 1})")
    if start.hi >= steps:
        raise fail("start", f"{start.hi} is not before the episode's end (steps: {steps})")
    if phase is not None and phase.hi >= period.lo:
        raise fail("phase", f"{phase.hi} is not below period {period.lo}")
    if receiver > bands:
        raise fail("receiver_bands", f"{receiver} is more than the {bands} bands")
    return Spec(name=name, number=number, width=width, period=period, duty_cycle=duty,
                freq=freq, start=start, phase=phase, bands=bands, steps=steps,
                receiver_bands=receiver, p_miss=probability("p_miss"),
                p_false_alarm=probability("p_false_alarm"), description=description,
                source=source)
