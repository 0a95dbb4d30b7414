"""The episode store: partial field episodes and full-state episodes in one SQLite file.

Paper section 3.3.2, step (iii): "store the reconstructed state sequences in a database".
Field state estimation (Figure 4) keeps three kinds of episode, each in a named
*collection* and each with its provenance (a JSON object: where it came from):

- ``partial``: what a fielded receiver recorded: per step the lowest band of the window
  it looked at (``actions``, ``(steps,)``) and the detector's reports there (``observed``,
  ``(steps, receiver_bands)``). Provenance: the controller, the field's name, the seed.
- ``reconstructed``: a full ``(steps, bands)`` state estimated from a partial episode,
  binarised, with the probabilities it was binarised from. Provenance: which partial
  episode, which reconstructor checkpoint, which threshold.
- ``generated``: a full state a generator emitted, primed with stored episodes.
  Provenance: the priming episodes, the generator's checkpoint, the threshold.
- ``full``: a simulated episode with its ground truth (for a lab set, or for scoring).

Grids are bit-packed (``numpy.packbits``: 20 bands x 100 steps is 250 bytes) and
probabilities float16. The file uses SQLite's WAL journal, so readers work while a writer
inserts; each batch of inserts is one transaction, so a writer killed mid-insert (even by
SIGKILL) leaves every committed batch and nothing of the one it was writing. Only the
standard library's ``sqlite3`` is used.

``rfdan store ls | show | export | import`` reads and moves stores (export to ``.npz``
and back). A missing file, a file that is not SQLite and an SQLite file that is not an
rfdan store each give one line and exit code 2.
"""
from __future__ import annotations

import io
import json
import sqlite3
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from rfdan.atomic import atomic_write_bytes
from rfdan.errors import RfdanError

FORMAT, VERSION = "rfdan-episode-store", 1
KINDS = ("partial", "reconstructed", "generated", "full")
SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS episodes (
    id INTEGER PRIMARY KEY,
    collection TEXT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('partial', 'reconstructed', 'generated', 'full')),
    steps INTEGER NOT NULL,
    bands INTEGER NOT NULL,
    receiver_bands INTEGER,          -- partial episodes
    actions BLOB,                    -- partial: int16 (steps,)
    observed BLOB,                   -- partial: packed bits (steps, receiver_bands)
    state BLOB,                      -- the others: packed bits (steps, bands)
    probability BLOB,                -- reconstructed: float16 (steps, bands)
    provenance TEXT NOT NULL,        -- JSON
    created REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS episodes_by_collection ON episodes (collection, kind, id);
"""


def pack(bits: np.ndarray) -> bytes:
    return np.packbits(np.asarray(bits, np.uint8).reshape(-1)).tobytes()


def unpack(blob: bytes, shape: tuple[int, ...]) -> np.ndarray:
    count = int(np.prod(shape))
    return np.unpackbits(np.frombuffer(blob, np.uint8), count=count).reshape(shape)


@dataclass(frozen=True)
class Episode:
    """One stored episode, decoded."""
    id: int
    collection: str
    kind: str
    provenance: dict[str, Any]
    steps: int
    bands: int
    actions: np.ndarray | None = None      # (steps,) int64, partial
    observed: np.ndarray | None = None     # (steps, receiver_bands) uint8, partial
    state: np.ndarray | None = None        # (steps, bands) uint8, the other kinds
    probability: np.ndarray | None = None  # (steps, bands) float32, reconstructed


class EpisodeStore:
    """An open store; ``EpisodeStore(path, create=True)`` makes one if it is missing."""

    def __init__(self, path: str | Path, create: bool = False, timeout: float = 30.0):
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise RfdanError(f"{self.path}: no such episode store")
        try:
            self.db = sqlite3.connect(self.path, timeout=timeout, isolation_level=None)
            tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master")}
        except sqlite3.DatabaseError as exc:
            raise RfdanError(f"{self.path}: not an SQLite file ({exc})") from None
        if not tables and create:
            self._enable_wal(timeout)  # kept by the file: readers beside a writer
            with self.transaction():
                for statement in SCHEMA.split(";"):
                    if statement.strip():
                        self.db.execute(statement)
                # OR IGNORE: another process may have made the same new store just now.
                self.db.execute("INSERT OR IGNORE INTO meta VALUES ('format', ?), ('version', ?)",
                                (FORMAT, str(VERSION)))
        self._check()  # before anything else touches a file that may not be ours
        self.db.execute("PRAGMA synchronous=NORMAL")  # with WAL: durable if we are killed

    def _enable_wal(self, timeout: float) -> None:
        """Switch the file to WAL. SQLite may answer "database is locked" at once, without
        waiting out the busy timeout, while another process makes the same new store;
        so retry until the timeout."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.db.execute("PRAGMA journal_mode=WAL")
                return
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) or time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def _check(self) -> None:
        try:
            meta = dict(self.db.execute("SELECT key, value FROM meta"))
        except sqlite3.DatabaseError:
            raise RfdanError(f"{self.path}: an SQLite file but not an rfdan episode store "
                             f"(no meta table)") from None
        if meta.get("format") != FORMAT:
            raise RfdanError(f"{self.path}: an SQLite file but not an rfdan episode store "
                             f"(format {meta.get('format')!r})")
        if meta.get("version") != str(VERSION):
            raise RfdanError(f"{self.path}: episode store version {meta.get('version')}; this "
                             f"rfdan reads version {VERSION}")

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> "EpisodeStore":
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    class _Transaction:
        def __init__(self, db: sqlite3.Connection):
            self.db = db

        def __enter__(self) -> None:
            self.db.execute("BEGIN IMMEDIATE")  # take the write lock now, not mid-batch

        def __exit__(self, kind: Any, *rest: Any) -> None:
            self.db.execute("COMMIT" if kind is None else "ROLLBACK")

    def transaction(self) -> "_Transaction":
        return self._Transaction(self.db)

    # -- writing: one transaction per batch -------------------------------------------
    def add_partial(self, collection: str, actions: np.ndarray, observed: np.ndarray,
                    bands: int, provenance: dict[str, Any] | list[dict[str, Any]]) -> list[int]:
        """Partial episodes: ``actions (n, steps)``, ``observed (n, steps, receiver_bands)``."""
        actions, observed = np.asarray(actions), np.asarray(observed, np.uint8)
        n, steps, k = observed.shape
        if actions.shape != (n, steps) or actions.min(initial=0) < 0 or \
                actions.max(initial=0) > bands - k:
            raise ValueError(f"actions must be (n, steps) = {(n, steps)} in 0..{bands - k}")
        rows = [(collection, "partial", steps, bands, k, actions[e].astype(np.int16).tobytes(),
                 pack(observed[e]), None, None) for e in range(n)]
        return self._insert(rows, provenance)

    def add_states(self, collection: str, kind: str, state: np.ndarray,
                   provenance: dict[str, Any] | list[dict[str, Any]],
                   probability: np.ndarray | None = None) -> list[int]:
        """Full-state episodes ``(n, steps, bands)`` of ``kind`` (not ``partial``)."""
        if kind not in KINDS[1:]:
            raise ValueError(f"kind must be one of {KINDS[1:]}, got {kind!r}")
        state = np.asarray(state, np.uint8)
        if state.max(initial=0) > 1:
            raise ValueError("state must be binary (0 = no signal, 1 = signal)")
        n, steps, bands = state.shape
        p16 = None if probability is None else np.asarray(probability, np.float16)
        rows = [(collection, kind, steps, bands, None, None, None, pack(state[e]),
                 None if p16 is None else p16[e].tobytes()) for e in range(n)]
        return self._insert(rows, provenance)

    def delete(self, collections: list[str]) -> int:
        """Remove every episode of ``collections`` in one transaction; returns the count."""
        with self.transaction():
            cursor = self.db.execute(
                f"DELETE FROM episodes WHERE collection IN ({','.join('?' * len(collections))})",
                collections)
        return cursor.rowcount

    def _insert(self, rows: list[tuple], provenance: dict | list[dict]) -> list[int]:
        each = provenance if isinstance(provenance, list) else [provenance] * len(rows)
        if len(each) != len(rows):
            raise ValueError(f"{len(each)} provenance entries for {len(rows)} episodes")
        now = time.time()
        ids = []
        with self.transaction():
            for row, prov in zip(rows, each):
                cursor = self.db.execute(
                    "INSERT INTO episodes (collection, kind, steps, bands, receiver_bands, "
                    "actions, observed, state, probability, provenance, created) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (*row, json.dumps(prov, sort_keys=True), now))
                ids.append(int(cursor.lastrowid))
        return ids

    # -- reading -------------------------------------------------------------------------
    def collections(self) -> list[dict[str, Any]]:
        """One summary per (collection, kind): count, shape, id range."""
        rows = self.db.execute(
            "SELECT collection, kind, COUNT(*), MIN(steps), MAX(steps), MIN(bands), "
            "MAX(bands), MIN(id), MAX(id) FROM episodes GROUP BY collection, kind "
            "ORDER BY MIN(id)")
        return [{"collection": c, "kind": k, "episodes": n,
                 "steps": s0 if s0 == s1 else f"{s0}-{s1}",
                 "bands": b0 if b0 == b1 else f"{b0}-{b1}", "ids": f"{i0}-{i1}"}
                for c, k, n, s0, s1, b0, b1, i0, i1 in rows]

    def episodes(self, collection: str | None = None, kind: str | None = None
                 ) -> Iterator[Episode]:
        """The stored episodes in id order (of one collection and kind, if named)."""
        where, args = [], []
        for column, value in (("collection", collection), ("kind", kind)):
            if value is not None:
                where.append(f"{column} = ?")
                args.append(value)
        sql = "SELECT * FROM episodes" + (" WHERE " + " AND ".join(where) if where else "")
        for row in self.db.execute(sql + " ORDER BY id", args):
            yield self._decode(row)

    def episode(self, episode_id: int) -> Episode:
        row = self.db.execute("SELECT * FROM episodes WHERE id = ?", (episode_id,)).fetchone()
        if row is None:
            raise RfdanError(f"{self.path}: no episode {episode_id}")
        return self._decode(row)

    def count(self) -> int:
        return int(self.db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def states(self, collection: str, kind: str | None = None) -> np.ndarray:
        """``(n, steps, bands)`` uint8: the full states of a collection, in id order."""
        grids = [e.state for e in self.episodes(collection, kind) if e.state is not None]
        if not grids:
            raise RfdanError(f"{self.path}: no full-state episodes in collection {collection!r}")
        return np.stack(grids)

    @staticmethod
    def _decode(row: tuple) -> Episode:
        (eid, collection, kind, steps, bands, k, actions, observed, state, probability,
         provenance, _created) = row
        return Episode(
            int(eid), collection, kind, json.loads(provenance), steps, bands,
            actions=None if actions is None else np.frombuffer(actions, np.int16).astype(np.int64),
            observed=None if observed is None else unpack(observed, (steps, k)),
            state=None if state is None else unpack(state, (steps, bands)),
            probability=None if probability is None else
            np.frombuffer(probability, np.float16).astype(np.float32).reshape(steps, bands))


# -- moving episodes: .npz export and import ----------------------------------------------
def export_npz(store: EpisodeStore, path: str | Path, collection: str | None = None) -> int:
    """Every episode (of one collection) to an ``.npz``, written atomically; returns the count."""
    arrays: dict[str, np.ndarray] = {}
    index = []
    for i, e in enumerate(store.episodes(collection)):
        index.append({"id": e.id, "collection": e.collection, "kind": e.kind,
                      "provenance": e.provenance, "steps": e.steps, "bands": e.bands})
        for name in ("actions", "observed", "state", "probability"):
            value = getattr(e, name)
            if value is not None:
                arrays[f"{i}.{name}"] = value
    if not index:
        raise RfdanError(f"{store.path}: nothing to export"
                         + (f" in collection {collection!r}" if collection else ""))
    buffer = io.BytesIO()
    np.savez_compressed(buffer, index=np.array(json.dumps({"format": FORMAT, "episodes": index})),
                        **arrays)
    atomic_write_bytes(path, buffer.getvalue())
    return len(index)


def import_npz(store: EpisodeStore, path: str | Path) -> int:
    """The episodes of an exported ``.npz`` into ``store`` (new ids); returns the count."""
    return add_export(store, read_export(path))


def read_export(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """An exported ``.npz``: its index and arrays (checked before any store is touched)."""
    try:
        with np.load(path) as data:
            index = json.loads(str(data["index"]))
            arrays = {k: data[k] for k in data.files if k != "index"}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise RfdanError(f"{path}: not an rfdan episode export ({exc})") from None
    if not isinstance(index, dict) or index.get("format") != FORMAT:
        raise RfdanError(f"{path}: not an rfdan episode export")
    return index, arrays


def add_export(store: EpisodeStore, export: tuple[dict[str, Any], dict[str, np.ndarray]]) -> int:
    """Insert what :func:`read_export` read; returns the count."""
    index, arrays = export
    # One transaction per run of episodes of one collection and kind, in the file's order.
    def key(i: int) -> tuple:
        e = index["episodes"][i]
        shapes = tuple(arrays[k].shape for k in (f"{i}.observed", f"{i}.state") if k in arrays)
        return e["collection"], e["kind"], e["bands"], shapes

    runs: list[list[int]] = []
    for i in range(len(index["episodes"])):
        if runs and key(i) == key(runs[-1][0]):
            runs[-1].append(i)
        else:
            runs.append([i])
    for run in runs:
        first = index["episodes"][run[0]]
        provenance = [index["episodes"][i]["provenance"] for i in run]
        stack = lambda name: np.stack([arrays[f"{i}.{name}"] for i in run])  # noqa: E731
        if first["kind"] == "partial":
            store.add_partial(first["collection"], stack("actions"), stack("observed"),
                              first["bands"], provenance)
        else:
            has_p = all(f"{i}.probability" in arrays for i in run)
            store.add_states(first["collection"], first["kind"], stack("state"), provenance,
                             stack("probability") if has_p else None)
    return len(index["episodes"])


# -- what `rfdan store ls` and `rfdan store show` print -----------------------------------
def listing(store: EpisodeStore) -> str:
    """One line per collection and kind."""
    rows = store.collections()
    if not rows:
        return f"{store.path}: empty episode store"
    header = f"{'collection':<32} {'kind':<13} {'episodes':>8} {'steps':>7} {'bands':>5}  ids"
    return "\n".join([f"{store.path}: {store.count()} episodes", header] + [
        f"{r['collection']:<32} {r['kind']:<13} {r['episodes']:>8} {r['steps']!s:>7} "
        f"{r['bands']!s:>5}  {r['ids']}" for r in rows])


def episode_text(e: Episode) -> str:
    """An episode as a time x band picture (rows: steps): partial ``@`` detected, ``o``
    looked and nothing detected, ``.`` not looked at; full ``#`` signal, ``.`` none;
    reconstructed P(signal) ``.`` < 0.1, ``:`` < 0.5, ``+`` < 0.9, ``#`` beside its state."""
    lines = [f"episode {e.id}: {e.kind}, collection {e.collection}, {e.steps} steps x "
             f"{e.bands} bands", f"provenance: {json.dumps(e.provenance, sort_keys=True)}"]
    for t in range(e.steps):
        if e.kind == "partial":
            row = np.full(e.bands, ".")
            k = e.observed.shape[1]
            row[e.actions[t]:e.actions[t] + k] = np.where(e.observed[t] == 1, "@", "o")
            picture = "".join(row)
        else:
            picture = "".join(np.where(e.state[t] == 1, "#", "."))
            if e.probability is not None:
                picture += "  " + "".join(np.array(list(".:+#"))[
                    np.digitize(e.probability[t], [0.1, 0.5, 0.9])])
        lines.append(f"{t:>4}  {picture}")
    return "\n".join(lines)
