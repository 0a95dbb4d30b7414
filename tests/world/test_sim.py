"""The simulator: the kernels equal their twins, and episodes mean what the spec says."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rfdan.world.sim import sample_episodes, sample_params
from rfdan.world.streams import generators
from rfdan.world.spec_file import load_spec, shipped_specs, spec_from_dict


@pytest.mark.parametrize("name", shipped_specs())
def test_numba_kernels_equal_numpy_twins(name):
    spec = load_spec(name)
    a = sample_episodes(spec, 500, np.random.default_rng(7), backend="numba")
    b = sample_episodes(spec, 500, np.random.default_rng(7), backend="numpy")
    assert a.state.tobytes() == b.state.tobytes()
    for key in ("count", "freq", "width", "period", "duty_cycle", "phase", "start"):
        assert np.array_equal(getattr(a.params, key), getattr(b.params, key)), key


@st.composite
def small_specs(draw):
    bands = draw(st.integers(4, 30))
    width_lo = draw(st.integers(2, 4))
    width_hi = draw(st.integers(width_lo, 4))
    number_hi = draw(st.integers(0, max(0, bands // width_hi)))
    period_lo = draw(st.integers(2, 9))
    duty_hi = draw(st.integers(1, period_lo - 1))
    steps = draw(st.integers(1, 40))
    return spec_from_dict({
        "bands": bands, "steps": steps,
        "number": [draw(st.integers(0, number_hi)), number_hi],
        "width": [width_lo, width_hi], "period": [period_lo, draw(st.integers(period_lo, 12))],
        "duty_cycle": [draw(st.integers(1, duty_hi)), duty_hi], "freq": "rand",
        "start": [0, draw(st.integers(0, steps - 1))],
    })


@settings(max_examples=40, deadline=None)
@given(spec=small_specs(), seed=st.integers(0, 2**32 - 1))
def test_twins_equal_on_random_specs(spec, seed):
    a = sample_episodes(spec, 20, np.random.default_rng(seed), backend="numba")
    b = sample_episodes(spec, 20, np.random.default_rng(seed), backend="numpy")
    assert a.state.tobytes() == b.state.tobytes()
    assert np.array_equal(a.params.freq, b.params.freq)
    check_semantics(a)


def check_semantics(batch):
    """Each pair behaves as section 3.1 describes, and nothing else is ever on."""
    p, (n, steps, bands) = batch.params, batch.state.shape
    t = np.arange(steps)
    for e in range(n):
        members = np.zeros(bands, dtype=bool)
        spans = np.zeros(bands, dtype=int)
        for q in range(p.count[e]):
            f, w, T, d = p.freq[e, q], p.width[e, q], p.period[e, q], p.duty_cycle[e, q]
            s, ph = p.start[e, q], p.phase[e, q]
            assert 0 <= f and f + w <= bands and 1 <= d < T and 0 <= ph < T
            spans[f:f + w] += 1
            members[[f, f + w - 1]] = True
            lower, upper = batch.state[e, :, f], batch.state[e, :, f + w - 1]
            # Off before the start, then exactly one member on at every step.
            assert np.array_equal(lower + upper, (t >= s).astype(np.uint8))
            after = lower[s:]
            # The lower member's pattern repeats with the drawn period ...
            assert np.array_equal(after[T:], after[:-T] if T < len(after) else after[:0])
            # ... it is on for duty_cycle steps of every full period ...
            for i in range(len(after) - T + 1):
                assert after[i:i + T].sum() == d
            # ... and the phase says where in its cycle the pair starts.
            if s < steps:
                assert after[0] == (ph < d)
            else:  # it starts after the episode's end: never on
                assert not lower.any() and not upper.any()
        assert spans.max(initial=0) <= 1, "pairs share a band"
        assert not batch.state[e][:, ~members].any(), "a band outside every pair is on"


def test_semantics_on_every_shipped_spec():
    for name in shipped_specs():
        spec = load_spec(name)
        if spec.changes is None and spec.classes is None:  # those: tests/world/test_worlds.py
            check_semantics(sample_episodes(spec, 300, np.random.default_rng(1)))


def test_spec_a_density_is_exactly_two_in_twenty():
    batch = sample_episodes(load_spec("A"), 1000, np.random.default_rng(0))
    assert (batch.state.sum(axis=2) == 2).all()
    assert batch.state.mean() == pytest.approx(2 / 20, abs=0)


def test_every_allowed_value_occurs():
    spec = load_spec("B2")
    p = sample_params(spec, 5000, np.random.default_rng(3))
    active = p.freq >= 0
    assert set(p.count) == {1, 2}
    assert set(p.width[active]) == {2, 3}
    assert set(p.period[active]) == {8, 9}
    assert set(p.duty_cycle[active]) == {4, 5}
    assert set(p.start[active]) == set(range(11))
    assert set(p.phase[active]) == set(range(9))
    assert set(p.phase[active & (p.period == 8)]) == set(range(8))
    assert set(p.freq[active & (p.width == 3)]) == set(range(18))
    assert set(p.freq[active & (p.width == 2)]) == set(range(19))


def test_placement_is_uniform_over_valid_configurations():
    """Spec A's pairs: compare the first pair's band with exact enumeration (chi-square)."""
    spec = load_spec("A")
    n = 40000
    freq = sample_params(spec, n, np.random.default_rng(11)).freq
    valid = [(a, b) for a, b in itertools.product(range(19), repeat=2) if abs(a - b) >= 2]
    expected = np.bincount([a for a, _ in valid], minlength=19) / len(valid) * n
    observed = np.bincount(freq[:, 0], minlength=19)
    chi2 = ((observed - expected) ** 2 / expected).sum()
    assert chi2 < 42.3  # the 0.1% point of chi-square with 18 degrees of freedom


def test_fixed_band_and_phase():
    spec = spec_from_dict({"number": 1, "width": 3, "period": 6, "duty_cycle": 2, "freq": 5,
                           "start": 4, "phase": 1, "steps": 20})
    batch = sample_episodes(spec, 3, np.random.default_rng(0))
    assert (batch.state == batch.state[0]).all()
    lower = batch.state[0, :, 5]
    assert lower.tolist() == [0] * 4 + [1, 0, 0, 0, 0, 1] * 2 + [1, 0, 0, 0]
    assert not batch.state[0, :, 6].any()


def test_same_seed_same_bytes_and_streams_differ():
    spec = load_spec("B2")
    a = sample_episodes(spec, 100, generators(5, 2)[0])
    b = sample_episodes(spec, 100, generators(5, 2)[0])
    c = sample_episodes(spec, 100, generators(6, 2)[0])
    assert a.state.tobytes() == b.state.tobytes() != c.state.tobytes()


def test_detector_model_rates_and_observation():
    spec = spec_from_dict({"number": 2, "width": 2, "period": [8, 9], "duty_cycle": 4,
                           "freq": "rand", "start": 0, "p_miss": 0.2, "p_false_alarm": 0.05,
                           "receiver_bands": 3})
    batch = sample_episodes(spec, 2000, np.random.default_rng(2))
    on = batch.state == 1
    miss = (batch.detections[on] == 0).mean()
    false_alarm = (batch.detections[~on] == 1).mean()
    assert abs(miss - 0.2) < 0.01 and abs(false_alarm - 0.05) < 0.003
    actions = np.arange(2000) % spec.n_actions
    sampled, observed = batch.observe(7, actions)
    assert (sampled.sum(axis=1) == 3).all()
    assert sampled[0, :3].all() and sampled[5, 5:8].all()
    assert np.array_equal(observed[sampled], batch.detections[:, 7][sampled])
    assert not observed[~sampled].any()
    with pytest.raises(ValueError):
        batch.observe(0, np.full(2000, spec.n_actions))


def test_ideal_detector_reports_truth_and_state_is_read_only():
    batch = sample_episodes(load_spec("A"), 5, np.random.default_rng(0))
    assert batch.detections is batch.state
    with pytest.raises(ValueError):
        batch.state[0, 0, 0] = 1
