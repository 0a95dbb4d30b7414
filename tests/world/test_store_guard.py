"""The episode store's write guard and checks (issue 51, class 5; rfdan/world/store.py).

Whatever SQLite refuses in a write (a read-only store, a full disk) is one line naming
the store, with nothing of the write kept; reads of a damaged store are one line; a
collection keeps one shape and a printable name; a sampled collection never repeats its
own episodes."""
from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from rfdan.errors import RfdanError
from rfdan.world.episode_set import store_spec_episodes
from rfdan.world.spec_file import load_spec
from rfdan.world.store import EpisodeStore


def states(n: int = 2, steps: int = 10, bands: int = 8) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 2, (n, steps, bands), dtype=np.uint8)


def test_a_write_to_a_read_only_store_is_one_line(tmp_path):
    path = tmp_path / "s.sqlite"
    with EpisodeStore(path, create=True) as store:
        store.add_states("a", "full", states(), {})
    with EpisodeStore(path, readonly=True) as store:
        with pytest.raises(RfdanError, match="s.sqlite: cannot write the store .*readonly"):
            store.add_states("b", "full", states(), {})
        assert store.count() == 2


def test_a_full_disk_is_one_line_and_keeps_nothing_of_the_write(tmp_path):
    path = tmp_path / "s.sqlite"
    with EpisodeStore(path, create=True) as store:
        store.add_states("a", "full", states(), {})
        pages = store.db.execute("PRAGMA page_count").fetchone()[0]
        store.db.execute(f"PRAGMA max_page_count = {pages}")  # the disk is full from now
        with pytest.raises(RfdanError, match="cannot write the store .*full.*nothing of "
                                             "this write was kept"):
            store.add_states("b", "full", states(400, 100, 20), {})
        assert store.count() == 2 and [c["collection"] for c in store.collections()] == ["a"]


def test_reads_of_a_damaged_store_and_a_huge_id_are_one_line(tmp_path):
    path = tmp_path / "s.sqlite"
    with EpisodeStore(path, create=True) as store:
        store.add_states("a", "full", states(), {})
        with pytest.raises(RfdanError, match="no episode 99999999999999999999"):
            store.episode(99999999999999999999)
        store.db.execute("DROP TABLE episodes")
        for read in (store.collections, store.count, lambda: list(store.episodes())):
            with pytest.raises(RfdanError, match="unreadable episode store .no such table"):
                read()


def test_a_collection_keeps_one_shape(tmp_path):
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        store.add_states("a", "full", states(steps=10, bands=8), {})
        with pytest.raises(RfdanError, match="holds episodes of 10 steps x 8 bands; these "
                                             "are 12 x 8"):
            store.add_states("a", "full", states(steps=12), {})
        store.add_states("b", "full", states(steps=12), {})  # another collection: fine


@pytest.mark.parametrize("name", ["", "   ", "a\nb", "tab\there", "x" * 201])
def test_a_collection_name_is_one_printable_line(tmp_path, name):
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        with pytest.raises(RfdanError, match="collection name"):
            store.add_states(name, "full", states(), {})
        assert store.count() == 0


def test_sampling_the_same_seed_into_a_collection_again_is_refused(tmp_path):
    path, spec = tmp_path / "s.sqlite", load_spec("A")
    store_spec_episodes(path, "lab", spec, 3, seed=0)
    with pytest.raises(RfdanError, match="already holds episodes of A drawn with seed 0"):
        store_spec_episodes(path, "lab", spec, 3, seed=0)
    store_spec_episodes(path, "lab", spec, 3, seed=1)  # new episodes: appended
    with EpisodeStore(path, readonly=True) as store:
        assert store.count() == 6
    with pytest.raises(RfdanError, match="holds episodes of 100 steps x 20 bands"):
        store_spec_episodes(path, "lab", load_spec("multiclass"), 3, seed=2)


def test_sqlite_errors_outside_the_guard_still_raise_for_a_bug(tmp_path):
    # The guard names the store for what SQLite refuses; a wrong statement is still a bug.
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        with pytest.raises(sqlite3.OperationalError):
            store.db.execute("SELECT nothing FROM nowhere")
