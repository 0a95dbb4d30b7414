"""The state generator (rfdan/fieldstate/generator.py): incremental emission, learning, same seed."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rfdan.errors import RfdanError
from rfdan.fieldstate.generator import GeneratorConfig, StateGenerator, emit, load_generator, train_generator


def test_emitting_step_by_step_equals_the_training_forward_pass():
    torch.manual_seed(0)
    net = StateGenerator(4)
    states = torch.from_numpy(np.random.default_rng(0).integers(0, 2, (2, 9, 5)).astype(np.float32))
    whole, _ = net(states)                                # (B, T, F) next-step logits
    first, memory = net(states[:, :3])
    parts = [first]
    for t in range(3, 9):
        step, memory = net(states[:, t:t + 1], memory)
        parts.append(step)
    torch.testing.assert_close(torch.cat(parts, 1), whole)


def periodic(n: int, steps: int, bands: int, rng) -> np.ndarray:
    """Each episode: one band on for 2 steps of every 4, at a random band and phase."""
    out = np.zeros((n, steps, bands), np.uint8)
    for e in range(n):
        band, phase = rng.integers(bands), rng.integers(4)
        out[e, :, band] = ((np.arange(steps) + phase) % 4) < 2
    return out


def test_the_generator_learns_a_periodic_signal_and_extends_it(tmp_path):
    rng = np.random.default_rng(1)
    stored = periodic(64, 16, 4, rng)
    path = train_generator(stored, GeneratorConfig(channels=8, iterations=300, batch_episodes=16,
                                                   lr=1e-2), tmp_path, log=lambda line: None)
    net = load_generator(path)
    primes = periodic(8, 16, 4, rng)
    emitted = emit(net, primes, prime=8, steps=24, rng=np.random.default_rng(2), rule="threshold")
    assert emitted.shape == (8, 24, 4) and np.array_equal(emitted[:, :8], primes[:, :8])
    expected = periodic_continuation(primes, 24)
    # Exact (all off would score 0.875), and beyond the stored length too.
    assert (emitted[:, 8:] == expected[:, 8:]).mean() > 0.99


def periodic_continuation(primes: np.ndarray, steps: int) -> np.ndarray:
    out = np.zeros((primes.shape[0], steps, primes.shape[2]), np.uint8)
    for t in range(steps):
        out[:, t] = primes[:, t % 4]  # period 4
    return out


def test_same_seed_same_emission_and_refusals(tmp_path):
    stored = periodic(8, 12, 3, np.random.default_rng(0))
    path = train_generator(stored, GeneratorConfig(channels=4, iterations=5, batch_episodes=4),
                           tmp_path, log=lambda line: None)
    net = load_generator(path)
    a = emit(net, stored, 4, 20, np.random.default_rng(5))
    b = emit(net, stored, 4, 20, np.random.default_rng(5))
    assert a.tobytes() == b.tobytes() and set(np.unique(a)) <= {0, 1}
    with pytest.raises(RfdanError, match="--rule: unknown rule 'median'"):
        emit(net, stored, 4, 20, np.random.default_rng(5), rule="median")
    with pytest.raises(RfdanError, match="--prime: must lie in 1..12"):
        emit(net, stored, 13, 20, np.random.default_rng(5))
    with pytest.raises(RfdanError, match="no such generator"):
        load_generator(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(RfdanError, match="not a readable rfdan generator"):
        load_generator(tmp_path / "junk.pt")
