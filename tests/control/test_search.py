"""The search diagnostics (rfdan/control/search.py) on a case worked by hand, and in
rfdan eval --json."""
from __future__ import annotations

import json

import numpy as np

from rfdan.control.search import first_detections, search_summary
from rfdan.world.sim import EpisodeBatch, PairParams
from rfdan.world.spec_file import spec_from_dict
from tiny import TINY


def hand_case(detect_pair1_at_4: bool = True) -> tuple[EpisodeBatch, np.ndarray]:
    """One episode, 8 bands, 6 steps, a window of 2 bands. Pair 0: bands 1-2, on at steps
    2-3; pair 1: band 6, on at steps 1 and 4. Looks: bands 0-1 at steps 0-2, 5-6 after."""
    spec = spec_from_dict({**TINY, "steps": 6, "receiver_bands": 2})
    state = np.zeros((1, 6, 8), np.uint8)
    state[0, 2:4, 1:3] = 1
    state[0, [1, 4], 6] = 1
    detections = state.copy()
    detections[0, 0, 1] = 1          # a false alarm in pair 0's band, looked at: not a find
    if not detect_pair1_at_4:
        detections[0, 4, 6] = 0      # the detector missed it
    params = PairParams(count=np.array([2]), freq=np.array([[1, 6]]), width=np.array([[2, 1]]),
                        period=np.array([[4, 4]]), duty_cycle=np.array([[2, 2]]),
                        phase=np.array([[0, 0]]), start=np.array([[0, 0]]))
    return EpisodeBatch(spec, state, detections, params), np.array([[0, 0, 0, 5, 5, 5]])


def test_first_detections_worked_by_hand():
    batch, actions = hand_case()
    # Pair 0: step 2 (the look covers band 1, on, detected; step 0's report is a false
    # alarm); pair 1: step 4 (step 1 it was on but not looked at).
    assert first_detections(batch, actions).tolist() == [[2, 4]]
    batch, actions = hand_case(detect_pair1_at_4=False)
    assert first_detections(batch, actions).tolist() == [[2, -1]]


def test_the_summary_splits_by_the_number_of_signals():
    signals = np.array([1, 2, 2])
    first = np.array([[3, -1], [0, -1], [5, 7]])  # episode 0 has one pair: its slot 1 is -1
    summary = search_summary(signals, first, np.array([1.0, 0.5, 0.75]),
                             np.array([0.9, 0.3, 0.5]))
    assert summary["signals_found"] == 4 / 5 and summary["signals_present"] == 5
    assert summary["first_detection_mean"] == (3 + 0 + 5 + 7) / 4
    assert summary["first_detection_median"] == 4.0
    assert summary["by_signals"] == {
        "1": {"episodes": 1, "cumulative_iou": 0.9, "signals_found": 1.0, "band_coverage": 1.0},
        "2": {"episodes": 2, "cumulative_iou": 0.4, "signals_found": 0.75,
              "band_coverage": 0.625}}
    assert summary["per_episode"]["first_detection"] == [[3], [0, -1], [5, 7]]
    none = search_summary(np.array([0]), np.full((1, 1), -1), np.array([0.1]), np.array([0.0]))
    assert none["signals_found"] is None and none["first_detection_mean"] is None


def test_eval_json_carries_the_search(run_cli, tmp_path):
    out = tmp_path / "e.json"
    r = run_cli("eval", "--controller", "expert", "--episodes", 20, "--json", out)
    assert r.code == 0 and "signals found:" in r.out
    search = json.loads(out.read_text())["search"]
    assert len(search["per_episode"]["signals"]) == 20
    assert 0 < search["signals_found"] <= 1
    assert sum(v["episodes"] for v in search["by_signals"].values()) == 20
