"""The episode store (rfdan/world/store.py): bit-packing, round trips, refusals, concurrency, SIGKILL."""
from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from rfdan.errors import RfdanError
from rfdan.world.store import EpisodeStore, pack, unpack
from rfdan.world.store_export import export_npz, import_npz


def test_grids_are_bit_packed_by_hand():
    bits = np.array([[1, 0, 1], [0, 0, 1]], np.uint8)  # 1 0 1 0 0 1, padded with 0 0
    assert pack(bits) == bytes([0b10100100])
    assert unpack(bytes([0b10100100]), (2, 3)).tolist() == bits.tolist()
    assert len(pack(np.ones((100, 20), np.uint8))) == 250


def fill(store, rng, n=5, steps=12, bands=8, k=2):
    actions = rng.integers(0, bands - k + 1, (n, steps))
    observed = rng.integers(0, 2, (n, steps, k)).astype(np.uint8)
    partial = store.add_partial("field-C2", actions, observed, bands,
                                [{"controller": "scan", "episode": e} for e in range(n)])
    probability = rng.random((n, steps, bands)).astype(np.float32)
    state = (probability >= 0.5).astype(np.uint8)
    recon = store.add_states("recon-C2", "reconstructed", state,
                             [{"partial": i, "threshold": 0.5} for i in partial], probability)
    return actions, observed, state, probability, partial, recon


def test_episodes_round_trip_with_their_provenance(tmp_path):
    rng = np.random.default_rng(0)
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        actions, observed, state, probability, partial, recon = fill(store, rng)
    with EpisodeStore(tmp_path / "s.sqlite") as store:  # reopened: what was committed
        got = list(store.episodes("field-C2", "partial"))
        assert [e.id for e in got] == partial
        assert np.array_equal(np.stack([e.actions for e in got]), actions)
        assert np.array_equal(np.stack([e.observed for e in got]), observed)
        assert got[3].provenance == {"controller": "scan", "episode": 3}
        assert np.array_equal(store.states("recon-C2"), state)
        e = store.episode(recon[2])
        assert e.provenance == {"partial": partial[2], "threshold": 0.5}
        np.testing.assert_allclose(e.probability, probability[2], atol=1e-3)  # float16
        summary = store.collections()
        assert [(r["collection"], r["kind"], r["episodes"]) for r in summary] == [
            ("field-C2", "partial", 5), ("recon-C2", "reconstructed", 5)]
        # The rollback journal (works on network filesystems) and rfdan's marks.
        assert store.db.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
        assert store.db.execute("PRAGMA application_id").fetchone()[0] == 0x72666461  # "rfda"
        assert store.db.execute("PRAGMA user_version").fetchone()[0] == 1
        assert store.delete(["recon-C2", "nothing"]) == 5 and store.count() == 5


def test_export_and_import_give_the_same_episodes(tmp_path):
    rng = np.random.default_rng(1)
    with EpisodeStore(tmp_path / "a.sqlite", create=True) as a:
        fill(a, rng)
        assert export_npz(a, tmp_path / "all.npz") == 10
        assert export_npz(a, tmp_path / "recon.npz", "recon-C2") == 5
        before = list(a.episodes())
    with EpisodeStore(tmp_path / "b.sqlite", create=True) as b:
        assert import_npz(b, tmp_path / "all.npz") == 10
        after = list(b.episodes())
    for x, y in zip(before, after, strict=True):
        assert (x.collection, x.kind, x.provenance) == (y.collection, y.kind, y.provenance)
        for name in ("actions", "observed", "state", "probability"):
            u, v = getattr(x, name), getattr(y, name)
            assert (u is None and v is None) or np.array_equal(u, v)


def test_store_cli(run_cli, tmp_path):
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        _, _, _, _, partial, recon = fill(store, np.random.default_rng(2))
    r = run_cli("store", "ls", tmp_path / "s.sqlite")
    assert r.code == 0 and "10 episodes" in r.out and "recon-C2" in r.out and "partial" in r.out
    r = run_cli("store", "show", tmp_path / "s.sqlite", partial[0])
    assert r.code == 0 and '"controller": "scan"' in r.out and len(r.out.splitlines()) == 14
    assert set(r.out.splitlines()[2].split()[1]) <= set(".o@")
    r = run_cli("store", "export", tmp_path / "s.sqlite", tmp_path / "x.npz", "--collection",
                "recon-C2")
    assert r.code == 0 and "exported 5 episodes" in r.out
    r = run_cli("store", "import", tmp_path / "new.sqlite", tmp_path / "x.npz")
    assert r.code == 0 and "imported 5 episodes" in r.out
    assert "recon-C2" in run_cli("store", "ls", tmp_path / "new.sqlite").out


def test_bad_stores_are_refused_in_one_line_and_left_alone(run_cli, tmp_path):
    corrupt = tmp_path / "corrupt.sqlite"
    corrupt.write_bytes(b"not a database at all " * 100)
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as db:
        db.execute("CREATE TABLE people (name TEXT)")
    foreign_bytes = foreign.read_bytes()
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        fill(store, np.random.default_rng(3), n=1)
    cases = [(("store", "ls", tmp_path / "missing.sqlite"), "missing.sqlite: no such episode store"),
             (("store", "ls", corrupt), "corrupt.sqlite: not an SQLite file"),
             (("store", "show", foreign, "1"), "foreign.sqlite: an SQLite file but not an rfdan "
                                               "episode store (no meta table)"),
             (("store", "show", tmp_path / "s.sqlite", "99"), "s.sqlite: no episode 99"),
             (("store", "import", tmp_path / "new.sqlite", corrupt), "not an rfdan episode export"),
             (("store", "export", tmp_path / "s.sqlite", tmp_path / "e.npz", "--collection",
               "nope"), "nothing to export in collection 'nope'")]
    for args, message in cases:
        r = run_cli(*args)
        assert r.code == 2 and message in r.err and len(r.err.strip().splitlines()) == 1, (args, r.err)
    assert foreign.read_bytes() == foreign_bytes  # not even its journal mode changed
    assert not (tmp_path / "new.sqlite").exists()  # a bad export is refused before the store is made
    with sqlite3.connect(tmp_path / "s.sqlite") as db:
        db.execute("PRAGMA user_version = 99")
    with pytest.raises(RfdanError, match="episode store version 99; this rfdan reads version 1"):
        EpisodeStore(tmp_path / "s.sqlite")
    with sqlite3.connect(tmp_path / "s.sqlite") as db:
        db.execute("PRAGMA application_id = 7")
    with pytest.raises(RfdanError, match=r"s.sqlite: an SQLite file but not an rfdan episode "
                                         r"store \(application_id 0x7\)"):
        EpisodeStore(tmp_path / "s.sqlite")


def test_a_store_made_before_the_marks_is_known_by_its_meta_table(tmp_path):
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        fill(store, np.random.default_rng(4), n=2)
    with sqlite3.connect(tmp_path / "s.sqlite") as db:  # as rfdan wrote stores before the marks
        db.execute("PRAGMA application_id = 0")
        db.execute("PRAGMA user_version = 0")
    with EpisodeStore(tmp_path / "s.sqlite") as store:
        assert store.count() == 4
    with sqlite3.connect(tmp_path / "s.sqlite") as db:
        db.execute("UPDATE meta SET value = '99' WHERE key = 'version'")
    with pytest.raises(RfdanError, match="episode store version 99; this rfdan reads version 1"):
        EpisodeStore(tmp_path / "s.sqlite")


def test_a_batch_that_fails_midway_leaves_nothing_of_itself(tmp_path):
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        fill(store, np.random.default_rng(5), n=2)
        before = store.count()
        state = np.zeros((4, 12, 8), np.uint8)
        # The third episode's provenance cannot be written: the insert raises inside its
        # transaction, after two rows of the batch went in.
        provenance = [{"ok": 0}, {"ok": 1}, {"bad": object()}, {"ok": 3}]
        with pytest.raises(TypeError):
            store.add_states("half", "generated", state, provenance)
        assert store.count() == before and all(c["collection"] != "half"
                                               for c in store.collections())
        store.add_states("whole", "generated", state, {"ok": True})  # the store still works
    with EpisodeStore(tmp_path / "s.sqlite") as store:
        assert store.count() == before + 4


def test_a_corrupt_episode_is_one_line_not_an_empty_grid(run_cli, tmp_path):
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        _, _, _, _, partial, recon = fill(store, np.random.default_rng(6), n=2)
    with sqlite3.connect(tmp_path / "s.sqlite") as db:
        db.execute("UPDATE episodes SET state = substr(state, 1, 3) WHERE id = ?", (recon[1],))
        db.execute("UPDATE episodes SET actions = x'00' WHERE id = ?", (partial[0],))
    for episode, what in ((recon[1], "3 bytes for (12, 8) bits"), (partial[0], "actions: 1 bytes")):
        r = run_cli("store", "show", tmp_path / "s.sqlite", episode)
        assert r.code == 2 and len(r.err.strip().splitlines()) == 1, r.err
        assert f"s.sqlite: episode {episode} is corrupt" in r.err and what in r.err, r.err


def test_a_store_on_a_read_only_file_is_read_and_never_written(run_cli, tmp_path):
    import os
    with EpisodeStore(tmp_path / "s.sqlite", create=True) as store:
        fill(store, np.random.default_rng(7), n=2)
    before = (tmp_path / "s.sqlite").read_bytes()
    (tmp_path / "s.sqlite").chmod(0o444)
    tmp_path.chmod(0o555)  # not even a journal could be made beside it
    try:
        r = run_cli("store", "ls", tmp_path / "s.sqlite")
        assert r.code == 0 and "4 episodes" in r.out, r.err
        assert run_cli("store", "show", tmp_path / "s.sqlite", 1).code == 0
        with EpisodeStore(tmp_path / "s.sqlite", readonly=True) as store:  # even as root
            with pytest.raises(sqlite3.OperationalError, match="readonly"):
                store.db.execute("DELETE FROM episodes")
        if os.geteuid() != 0:  # root writes anyway: the refusal is seen only as a user
            r = run_cli("store", "import", tmp_path / "s.sqlite", tmp_path / "s.sqlite")
            assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    finally:
        tmp_path.chmod(0o755)
    assert (tmp_path / "s.sqlite").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.sqlite"]


def test_merge_copies_a_cells_store_once_renumbering_its_links(tmp_path):
    from rfdan.world.store import merge_store
    rng = np.random.default_rng(8)
    with EpisodeStore(tmp_path / "cell.sqlite", create=True) as cell:
        _, _, state, _, partial, recon = fill(cell, rng, n=3)
        cell.add_states("gen", "generated", state, [{"primed_with": i, "episode": 9}
                                                     for i in recon])
        original = list(cell.episodes())
    with EpisodeStore(tmp_path / "shared.sqlite", create=True) as shared:
        fill(shared, rng, n=2)  # its own field-C2 and recon-C2, replaced by the cell's
        shared.add_states("kept", "full", state[:1], {"spec": "A"})
        assert merge_store(shared, tmp_path / "cell.sqlite") == 9
        assert merge_store(shared, tmp_path / "cell.sqlite") == 0  # copied once
        counts = {c["collection"]: c["episodes"] for c in shared.collections()}
        assert counts == {"field-C2": 3, "recon-C2": 3, "gen": 3, "kept": 1}
        copied = {(e.collection, e.kind): [] for e in original}
        for e in shared.episodes():
            if e.collection != "kept":
                copied[(e.collection, e.kind)].append(e)
        for e in original:
            twin = copied[(e.collection, e.kind)].pop(0)
            for name in ("actions", "observed", "state"):
                u, v = getattr(e, name), getattr(twin, name)
                assert (u is None and v is None) or np.array_equal(u, v)
            link = {"reconstructed": "partial", "generated": "primed_with"}.get(e.kind)
            if link:  # the link points at the copy of the episode it pointed at
                pointed = shared.episode(twin.provenance[link])
                old = next(o for o in original if o.id == e.provenance[link])
                assert pointed.kind == old.kind and pointed.collection == old.collection
                assert np.array_equal(pointed.state if old.state is not None else
                                      pointed.observed, old.state if old.state is not None
                                      else old.observed)
                assert twin.provenance[link] != e.provenance[link] or pointed.id == old.id
            else:
                assert twin.provenance == e.provenance
    with EpisodeStore(tmp_path / "cell.sqlite") as cell:  # the cell's store changed: copied again
        cell.delete(["gen"])
    with EpisodeStore(tmp_path / "shared.sqlite") as shared:
        assert merge_store(shared, tmp_path / "cell.sqlite") == 6
        assert "gen" in {c["collection"] for c in shared.collections()}  # not the cell's to drop


WRITER = """
import sys, numpy as np
from rfdan.world.store import EpisodeStore
path, batches, size = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = np.random.default_rng(0)
mode = sys.argv[4] if len(sys.argv) > 4 else ""
slow = mode == "slow"  # SQLite made slow, so that a batch takes seconds to insert
lockstep = mode == "lockstep"  # each batch waits for a line on stdin, sent by the reader
with EpisodeStore(path, create=True) as store:
    if slow:
        import time
        store.db.set_progress_handler(lambda: time.sleep(0.001) or 0, 100)
    for b in range(batches):
        if lockstep:
            sys.stdin.readline()
        state = rng.integers(0, 2, (size, 100, 20)).astype(np.uint8)
        print(f"begin {b}", flush=True)
        store.add_states("gen", "generated", state, {"batch": b})
        print(f"committed {(b + 1) * size}", flush=True)
"""


def test_readers_work_while_a_writer_inserts(tmp_path):
    # In lockstep, so that a reader starved of CPU cannot miss the writer's life (it once
    # did on CI: the writer had committed all 40 batches before the first read).
    path = tmp_path / "s.sqlite"
    EpisodeStore(path, create=True).close()
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path), "40", "50", "lockstep"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    seen = []
    with EpisodeStore(path) as reader:
        for b in range(40):
            writer.stdin.write("go\n")
            writer.stdin.flush()
            assert writer.stdout.readline().strip() == f"begin {b}"
            seen.append(reader.count())  # while it inserts: never "database is locked"
            assert seen[-1] in (50 * b, 50 * (b + 1))  # never half a batch
            assert writer.stdout.readline().strip() == f"committed {50 * (b + 1)}"
            seen.append(reader.count())
            assert seen[-1] == 50 * (b + 1)  # a committed batch is seen at once
    writer.stdin.close()
    assert writer.wait() == 0 and seen == sorted(seen) and seen[-1] == 2000


@pytest.mark.slow
@pytest.mark.parametrize("journal", ["delete", "wal"])
def test_a_writer_killed_mid_insert_leaves_every_committed_batch(tmp_path, journal):
    path = tmp_path / "s.sqlite"
    EpisodeStore(path, create=True, journal=journal).close()
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path), "5", "3000", "slow"],
                              stdout=subprocess.PIPE, text=True)
    lines = []
    while not lines or lines[-1] != "begin 2":  # two batches committed, the third begun
        lines.append(writer.stdout.readline().strip())
    time.sleep(0.5)
    assert writer.poll() is None
    writer.send_signal(signal.SIGKILL)  # in the middle of the third batch's transaction
    writer.wait()
    # The killed batch's rows were on disk, in the WAL or in the file (its journal kept
    # the old pages), when it died.
    assert "committed 6000" in lines
    assert (tmp_path / {"wal": "s.sqlite-wal", "delete": "s.sqlite-journal"}[journal]).is_file()
    with EpisodeStore(path) as store:
        assert store.db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert store.count() == 6000  # both committed batches, nothing of the third
        last = store.episode(6000)
        assert last.state.shape == (100, 20) and last.provenance == {"batch": 1}


def test_writers_that_make_the_same_new_store_at_once_all_succeed(tmp_path):
    path = tmp_path / "s.sqlite"
    writers = [subprocess.Popen([sys.executable, "-c", WRITER, str(path), "3", "10"],
                                stdout=subprocess.DEVNULL) for _ in range(4)]
    assert [w.wait() for w in writers] == [0, 0, 0, 0]
    with EpisodeStore(path) as store:
        assert store.count() == 4 * 3 * 10


def test_export_reports_its_progress(tmp_path, monkeypatch):
    from rfdan.world import store_export
    monkeypatch.setattr(store_export, "PROGRESS_EVERY", 4)
    lines: list[str] = []
    with EpisodeStore(tmp_path / "a.sqlite", create=True) as a:
        fill(a, np.random.default_rng(1))
        assert export_npz(a, tmp_path / "all.npz", log=lines.append) == 10
    assert [line.split(" of ")[0] for line in lines] == [
        "read 4 episodes", "read 8 episodes", f"compressing 10 episodes into {tmp_path / 'all.npz'}"]
