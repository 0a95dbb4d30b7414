"""Reading and validating spec files: YAML to a :class:`~rfdan.world.spec.Spec`, or one clear line.

Paper section 3.1 ("Environment Spec Details") and Table 1; the keys are described in
``rfdan/world/spec.py``. :func:`load_spec` reads a file (a path, or the name of a shipped spec
in ``specs/``); :func:`spec_from_dict` validates parsed data in small named steps (the
keys; the values one by one; the pair ranges together; the ``changes`` and ``classes``
blocks). Every problem is a :class:`~rfdan.errors.SpecError` naming the file, the key and
what is wrong, so the CLI prints one line and exits with code 2.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, overload

from rfdan.errors import SpecError, brief, file_name
from rfdan.shipped import SPEC_DIR, parse_yaml, shipped_names
from rfdan.world.spec import (
    CLASS_NAMES,
    OPTIONAL_KEYS,
    PAIR_KEYS,
    REDRAWABLE,
    Changes,
    Classes,
    IntRange,
    Spec,
)


def shipped_specs() -> list[str]:
    """Names of the specs that ship with rfdan (``specs/*.yaml``)."""
    return shipped_names(SPEC_DIR)


def resolve_spec_path(ref: str | Path) -> Path:
    """A path to a spec file, or the name of a shipped spec (``"B1"``), to a path."""
    path = Path(ref)
    if path.is_file():
        return path
    # A bare name ("B1", "B1.yaml") or "specs/B1.yaml" from outside the repository.
    if path.parent in (Path("."), Path("specs")):
        shipped = SPEC_DIR / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
        if shipped.is_file():
            return shipped
    raise SpecError(f"{ref}: no such spec file, and no shipped spec of that name "
                    f"(shipped: {', '.join(shipped_specs())})")


def load_spec(ref: str | Path) -> Spec:
    """Read and validate a spec file (a path, or the name of a shipped spec)."""
    path = resolve_spec_path(ref)
    data = parse_yaml(path)
    if data is None:
        raise SpecError(f"{path}: the file is empty")
    return spec_from_dict(data, source=str(path), default_name=path.stem)


class _Reader:
    """Reads typed values out of a spec mapping; every problem is a one-line SpecError."""

    def __init__(self, values: dict[str, Any], source: str):
        self.values, self.source = values, source

    def fail(self, key: str, problem: str) -> SpecError:
        return SpecError(f"{self.source}: {key}: {problem}")

    def integer(self, key: str, value: Any, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {brief(value)}")
        if value < minimum:
            raise self.fail(key, f"must be at least {minimum}, got {value}")
        return value

    @overload
    def int_range_of(self, key: str, value: Any, minimum: int,
                     allow_rand: Literal[False] = False) -> IntRange: ...
    @overload
    def int_range_of(self, key: str, value: Any, minimum: int,
                     allow_rand: bool) -> IntRange | None: ...
    def int_range_of(self, key: str, value: Any, minimum: int,
                     allow_rand: bool = False) -> IntRange | None:
        """A scalar (fixed), ``[lo, hi]`` or, with ``allow_rand``, ``rand`` (None)."""
        if allow_rand and value == "rand":
            return None
        if isinstance(value, list):
            if len(value) != 2:
                raise self.fail(key, f"a range is [lo, hi], got {brief(value)}")
            lo, hi = (self.integer(key, v, minimum) for v in value)
            if lo > hi:
                raise self.fail(key, f"range [{lo}, {hi}] has lo > hi")
            return IntRange(lo, hi)
        if isinstance(value, str):
            what = "rand, an integer or [lo, hi]" if allow_rand else "an integer or [lo, hi]"
            raise self.fail(key, f"must be {what}, got {brief(value)}")
        v = self.integer(key, value, minimum)
        return IntRange(v, v)

    def int_range(self, key: str, minimum: int, allow_rand: bool = False) -> IntRange | None:
        return self.int_range_of(key, self.values[key], minimum, allow_rand)

    def probability(self, key: str) -> float:
        value = self.values[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {brief(value)}")
        if not 0.0 <= value < 1.0:
            raise self.fail(key, f"must be in [0, 1), got {value}")
        return float(value)

    def text(self, key: str, value: Any, non_empty: bool) -> str:
        if not isinstance(value, str) or (non_empty and not value):
            raise self.fail(key, f"must be a {'non-empty ' if non_empty else ''}string, "
                                 f"got {brief(value)}")
        return value


def _check_keys(data: Any, source: str) -> dict[str, Any]:
    """The mapping with the defaults filled in; unknown and missing keys are refused."""
    if not isinstance(data, dict):
        raise SpecError(f"{source}: a spec must be a mapping of keys to values, "
                        f"got {type(data).__name__}")
    allowed = set(PAIR_KEYS) | set(OPTIONAL_KEYS)
    for key in data:
        if key not in allowed:
            raise SpecError(f"{source}: {key}: unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in PAIR_KEYS:
        if key not in data:
            raise SpecError(f"{source}: {key}: missing (required: {', '.join(PAIR_KEYS)})")
    return {**OPTIONAL_KEYS, **data}


def _read_pairs(r: _Reader) -> dict[str, Any]:
    """The spectrum, the pair ranges and the receiver, each checked on its own."""
    return dict(bands=r.integer("bands", r.values["bands"], 2),
                steps=r.integer("steps", r.values["steps"], 1),
                number=r.int_range("number", 0), width=r.int_range("width", 2),
                period=r.int_range("period", 2), duty_cycle=r.int_range("duty_cycle", 1),
                freq=r.int_range("freq", 0, allow_rand=True), start=r.int_range("start", 0),
                phase=r.int_range("phase", 0, allow_rand=True),
                receiver_bands=r.integer("receiver_bands", r.values["receiver_bands"], 1),
                p_miss=r.probability("p_miss"), p_false_alarm=r.probability("p_false_alarm"))


def _check_pairs_fit(r: _Reader, v: dict[str, Any]) -> None:
    """The pair ranges together: every allowed pair fits, and pairs never share a band."""
    bands, width, number, freq = v["bands"], v["width"], v["number"], v["freq"]
    period, duty, phase = v["period"], v["duty_cycle"], v["phase"]
    if width.hi > bands:
        raise r.fail("width", f"a pair of width {width.hi} does not fit in {bands} bands")
    if duty.hi >= period.lo:
        raise r.fail("duty_cycle", f"{duty.hi} is not below period {period.lo} "
                                   "(every allowed pair needs duty_cycle < period)")
    if number.hi * width.hi > bands:
        raise r.fail("number", f"{number.hi} pairs of width {width.hi} cannot be placed in "
                               f"{bands} bands without sharing a band")
    if freq is not None:
        if number.hi > 1:
            raise r.fail("freq", "a fixed band or band range needs number: 1 "
                                 "(several pairs would share it); use rand")
        if freq.hi + width.hi > bands:
            raise r.fail("freq", f"a pair of width {width.hi} at band {freq.hi} "
                                 f"runs past the last band ({bands - 1})")
    if v["start"].hi >= v["steps"]:
        raise r.fail("start", f"{v['start'].hi} is not before the episode's end "
                              f"(steps: {v['steps']})")
    if phase is not None and phase.hi >= period.lo:
        raise r.fail("phase", f"{phase.hi} is not below period {period.lo}")
    if v["receiver_bands"] > bands:
        raise r.fail("receiver_bands", f"{v['receiver_bands']} is more than the {bands} bands")


def _check_multiclass(r: _Reader, v: dict[str, Any]) -> None:
    """A ``classes`` block excludes ``changes`` and a noisy detector, and must fit."""
    classes, number, width = v["classes"], v["number"], v["width"]
    if classes is None:
        if r.values["classifier"] is not None:
            raise r.fail("classifier", "only a spec with classes has a classifier")
        return
    if v["changes"] is not None:
        raise r.fail("changes", "a multi-class spec (classes) cannot also change; "
                                "use one or the other")
    if v["p_miss"] or v["p_false_alarm"]:
        raise r.fail("classes", "the multi-class world assumes an ideal detector "
                                "(set p_miss and p_false_alarm to 0)")
    room = (number.hi * width.hi + classes.burst_number.hi
            + classes.hopper_number.hi * classes.hopper_span.hi)
    if room > v["bands"]:
        raise r.fail("classes", f"at most {number.hi} pairs, {classes.burst_number.hi} "
                                f"bursts and {classes.hopper_number.hi} hoppers need "
                                f"{room} bands, more than the {v['bands']} there are")
    if v["freq"] is not None:
        raise r.fail("freq", "a multi-class spec needs freq: rand")


def spec_from_dict(data: Any, source: str = "<dict>", default_name: str = "spec") -> Spec:
    """Validate a spec given as data (the parsed YAML); see the module docstring."""
    r = _Reader(_check_keys(data, source), source)
    name = r.values["name"] if r.values["name"] is not None else default_name
    v = _read_pairs(r)
    _check_pairs_fit(r, v)
    v["changes"] = _changes(r.values["changes"], r, v["freq"])
    v["classes"] = _classes(r.values["classes"], r.values["classifier"], r)
    _check_multiclass(r, v)
    return Spec(name=file_name(r.text("name", name, non_empty=True), f"{source}: name", SpecError),
                description=r.text("description", r.values["description"], non_empty=False),
                source=source, **v)


def _mapping(value: Any, key: str, allowed: tuple[str, ...], required: tuple[str, ...],
             r: _Reader) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise r.fail(key, f"must be a mapping with keys {', '.join(allowed)}, got {brief(value)}")
    for k in value:
        if k not in allowed:
            raise r.fail(f"{key}.{k}", f"unknown key (allowed: {', '.join(allowed)})")
    for k in required:
        if k not in value:
            raise r.fail(f"{key}.{k}", "missing")
    return value


def _changes(value: Any, r: _Reader, freq: IntRange | None) -> Changes | None:
    if value is None:
        return None
    value = _mapping(value, "changes", ("every", "redraw"), ("every", "redraw"), r)
    every = r.int_range_of("changes.every", value["every"], 1)
    redraw = value["redraw"]
    if not isinstance(redraw, list) or not redraw or any(x not in REDRAWABLE for x in redraw):
        raise r.fail("changes.redraw", f"must be a non-empty list of {', '.join(REDRAWABLE)}, "
                                     f"got {brief(redraw)}")
    if len(set(redraw)) != len(redraw):
        raise r.fail("changes.redraw", f"lists a key twice: {redraw!r}")
    if "freq" in redraw and freq is not None:
        raise r.fail("changes.redraw", "redrawing freq needs freq: rand")
    return Changes(every, tuple(x for x in REDRAWABLE if x in redraw))


def _classes(value: Any, classifier: Any, r: _Reader) -> Classes | None:
    if value is None:
        return None
    value = _mapping(value, "classes", ("burst", "hopper"), ("burst", "hopper"), r)
    burst = _mapping(value["burst"], "classes.burst", ("number", "p_on", "p_off"),
                     ("number", "p_on", "p_off"), r)
    hopper = _mapping(value["hopper"], "classes.hopper", ("number", "span", "dwell"),
                      ("number", "span", "dwell"), r)

    def unit(key: str, v: Any, open_low: bool) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                (0 < v if open_low else 0 <= v) and v <= 1):
            raise r.fail(key, f"must be a number in {'(0' if open_low else '[0'}, 1], got {brief(v)}")
        return float(v)

    classifier = {} if classifier is None else _mapping(
        classifier, "classifier", ("confusion", "confidence"), (), r)
    n = len(CLASS_NAMES)
    confusion = classifier.get("confusion", [[float(i == j) for j in range(n)] for i in range(n)])
    if (not isinstance(confusion, list) or len(confusion) != n
            or any(not isinstance(row, list) or len(row) != n for row in confusion)):
        raise r.fail("classifier.confusion", f"must be {n} rows of {n} numbers (true class "
                                           f"{', '.join(CLASS_NAMES)} by reported class)")
    rows = []
    for i, row in enumerate(confusion):
        values = [unit(f"classifier.confusion[{i}]", v, False) for v in row]
        if abs(sum(values) - 1) > 1e-6:
            raise r.fail(f"classifier.confusion[{i}]", f"a row must sum to 1, got {sum(values):g}")
        rows.append(tuple(values))
    span = r.int_range_of("classes.hopper.span", hopper["span"], 2)
    return Classes(
        burst_number=r.int_range_of("classes.burst.number", burst["number"], 0),
        burst_p_on=unit("classes.burst.p_on", burst["p_on"], True),
        burst_p_off=unit("classes.burst.p_off", burst["p_off"], True),
        hopper_number=r.int_range_of("classes.hopper.number", hopper["number"], 0),
        hopper_span=span, hopper_dwell=r.int_range_of("classes.hopper.dwell", hopper["dwell"], 1),
        confusion=tuple(rows),
        confidence=unit("classifier.confidence", classifier.get("confidence", 1.0), True))
