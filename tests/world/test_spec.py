"""Spec files: the shipped specs hold Table 1's values; bad specs are refused clearly."""
from __future__ import annotations

import pytest
import yaml

from rfdan.errors import SpecError
from rfdan.world.spec import IntRange
from rfdan.world.spec_file import load_spec, shipped_specs, spec_from_dict

# The paper's Table 1, column by column: number, width, period, duty cycle, start.
TABLE_1 = {
    "A": ((2, 2), (2, 2), (8, 9), (4, 4), (0, 0)),
    "B1": ((1, 2), (2, 3), (8, 9), (4, 5), (0, 0)),
    "B2": ((1, 2), (2, 3), (8, 9), (4, 5), (0, 10)),
    "C1": ((1, 2), (3, 3), (8, 9), (4, 4), (0, 0)),
    "C2": ((2, 2), (2, 2), (6, 9), (2, 5), (0, 0)),
    "F1": ((1, 1), (3, 3), (8, 9), (4, 4), (0, 0)),
    "F2": ((2, 2), (2, 2), (8, 9), (7, 7), (5, 10)),
    "F3": ((1, 2), (2, 3), (6, 7), (3, 4), (0, 5)),
}

GOOD = {"number": 2, "width": 2, "period": [8, 9], "duty_cycle": 4, "freq": "rand", "start": 0}


def test_shipped_specs_are_table_1():
    worlds = {"stationary", "nonstationary", "multiclass"}  # section 4.2 (tests/world/test_worlds.py)
    assert shipped_specs() == sorted(set(TABLE_1) | worlds)
    for name, ranges in TABLE_1.items():
        spec = load_spec(f"specs/{name}.yaml")
        got = tuple((getattr(spec, k).lo, getattr(spec, k).hi)
                    for k in ("number", "width", "period", "duty_cycle", "start"))
        assert got == ranges, name
        assert spec.freq is None and spec.phase is None
        assert (spec.bands, spec.steps, spec.receiver_bands) == (20, 100, 1)
        assert spec.name == name and not spec.noisy


def test_shipped_spec_by_name_and_round_trip(tmp_path):
    spec = load_spec("B2")
    assert spec == load_spec("B2.yaml") == load_spec("specs/B2.yaml")
    path = tmp_path / "copy.yaml"
    path.write_text(spec.to_yaml())
    assert load_spec(path) == spec


def test_defaults_and_extensions():
    spec = spec_from_dict({**GOOD, "phase": [0, 3], "receiver_bands": 2, "p_miss": 0.1})
    assert spec.phase == IntRange(0, 3) and spec.n_actions == 19 and spec.noisy
    assert spec_from_dict(GOOD).name == "spec"


BAD = [
    ({**GOOD, "colour": 3}, "colour: unknown key"),
    ({k: v for k, v in GOOD.items() if k != "period"}, "period: missing"),
    ({**GOOD, "width": "two"}, "width: must be an integer or [lo, hi]"),
    ({**GOOD, "width": 2.5}, "width: must be an integer, got 2.5"),
    ({**GOOD, "start": True}, "start: must be an integer, got True"),
    ({**GOOD, "period": [9, 8]}, "period: range [9, 8] has lo > hi"),
    ({**GOOD, "period": [8, 9, 10]}, "period: a range is [lo, hi]"),
    ({**GOOD, "number": -1}, "number: must be at least 0, got -1"),
    ({**GOOD, "period": 0, "duty_cycle": 0}, "period: must be at least 2, got 0"),
    ({**GOOD, "duty_cycle": 0}, "duty_cycle: must be at least 1, got 0"),
    ({**GOOD, "width": 1}, "width: must be at least 2, got 1"),
    ({**GOOD, "bands": 0}, "bands: must be at least 2, got 0"),
    ({**GOOD, "duty_cycle": [4, 8]}, "duty_cycle: 8 is not below period 8"),
    ({**GOOD, "width": 25}, "width: a pair of width 25 does not fit in 20 bands"),
    ({**GOOD, "number": 11}, "number: 11 pairs of width 2 cannot be placed in 20 bands"),
    ({**GOOD, "freq": 3}, "freq: a fixed band or band range needs number: 1"),
    ({**GOOD, "number": 1, "freq": 19}, "freq: a pair of width 2 at band 19 runs past"),
    ({**GOOD, "freq": "random"}, "freq: must be rand, an integer or [lo, hi]"),
    ({**GOOD, "start": 100}, "start: 100 is not before the episode's end"),
    ({**GOOD, "phase": 8}, "phase: 8 is not below period 8"),
    ({**GOOD, "receiver_bands": 21}, "receiver_bands: 21 is more than the 20 bands"),
    ({**GOOD, "p_miss": 1.5}, "p_miss: must be in [0, 1), got 1.5"),
    ({**GOOD, "p_false_alarm": "low"}, "p_false_alarm: must be a number"),
    ({**GOOD, "name": ""}, "name: must be a non-empty string"),
    ([1, 2], "a spec must be a mapping"),
]


@pytest.mark.parametrize("data, message", BAD, ids=[m.split(":")[0] + str(i) for i, (_, m) in enumerate(BAD)])
def test_bad_spec_names_file_key_and_problem(tmp_path, data, message):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError) as info:
        load_spec(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text


@pytest.mark.parametrize("text, message", [
    ("", "the file is empty"),
    ("# only a comment\n", "the file is empty"),
    ("number: [1, 2\nwidth: 2\n", "YAML syntax error at line"),
])
def test_unreadable_files(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SpecError, match=message):
        load_spec(path)


def test_missing_spec_lists_shipped():
    with pytest.raises(SpecError, match=r"nope.yaml: no such spec file.*shipped: A, B1"):
        load_spec("nope.yaml")
