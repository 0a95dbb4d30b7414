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
probabilities float16. Each batch of inserts is one transaction, so a writer killed
mid-insert (even by SIGKILL) leaves every committed batch and nothing of the one it was
writing, and a batch that raises midway leaves nothing of itself. Only the standard
library's ``sqlite3`` is used.

**Where a store may live.** New stores use SQLite's rollback journal (``journal="delete"``),
which works on any filesystem whose locks work, network ones included; WAL
(``journal="wal"``: readers never wait for a writer) needs every process on one host, as
SQLite's documentation says, so it is opt-in, for a local disk. Readers beside a writer work
in both (a reader waits out a commit). An rfdan store is marked by ``PRAGMA application_id``
(:data:`APPLICATION_ID`, "rfda") and ``PRAGMA user_version`` (:data:`VERSION`); files made
before those marks are known by their ``meta`` table. A grid never has two processes write
one store: each cell writes a store of its own and the client alone copies it into the
shared one, between stages, with :func:`merge_store` (``rfdan/experiments/table4.py``);
cells only read that one, opened ``readonly``. Provenance keys that name another episode of
the same store (:data:`ID_KEYS`) are renumbered by the copy.

``rfdan store ls | show`` reads stores; ``rfdan store export | import`` moves them
(``rfdan/world/store_export.py``: to ``.npz`` and back). A missing file, a file that is
not SQLite, an SQLite file that is not an rfdan store and a damaged episode each give one
line and exit code 2.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import sqlite3
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rfdan.errors import RfdanError, brief

FORMAT, VERSION = "rfdan-episode-store", 1
APPLICATION_ID = int.from_bytes(b"rfda", "big")  # PRAGMA application_id of every rfdan store
JOURNALS = ("delete", "wal")
ID_KEYS = ("partial", "primed_with")  # provenance keys holding an episode id of the same store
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


def check_collection_name(name: str, where: str) -> str:
    """A collection's name: one line of at most 200 printable characters, not empty (it
    is shown in listings and named on command lines)."""
    if not isinstance(name, str) or not name.strip() or len(name) > 200 or \
            any(not c.isprintable() for c in name):
        raise RfdanError(f"{where}: collection name {brief(name)} must be 1 to 200 printable "
                         "characters, not blank, no newline or other control character")
    return name


def pack(bits: np.ndarray) -> bytes:
    return np.packbits(np.asarray(bits, np.uint8).reshape(-1)).tobytes()


def unpack(blob: bytes, shape: tuple[int, ...]) -> np.ndarray:
    count = int(np.prod(shape))
    if len(blob) != -(-count // 8):  # unpackbits would pad a short blob with zeros
        raise ValueError(f"{len(blob)} bytes for {shape} bits (needs {-(-count // 8)})")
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

    def __init__(self, path: str | Path, create: bool = False, timeout: float = 30.0,
                 journal: str = "delete", readonly: bool = False):
        self.path = Path(path)
        self._depth = 0  # nested transactions join the outermost
        if journal not in JOURNALS:
            raise ValueError(f"journal must be one of {JOURNALS}, got {journal!r}")
        if create and readonly:
            raise ValueError("a store opened readonly cannot be created")
        if not create and not self.path.is_file():
            raise RfdanError(f"{self.path}: no such episode store")
        try:
            if readonly:  # never writes, not even a journal: a read-only mount, a cell's read
                self.db = sqlite3.connect(self.path.resolve().as_uri() + "?mode=ro", uri=True,
                                          timeout=timeout, isolation_level=None)
            else:
                self.db = sqlite3.connect(self.path, timeout=timeout, isolation_level=None)
            tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master")}
        except sqlite3.DatabaseError as exc:
            raise RfdanError(f"{self.path}: not an SQLite file, or not readable ({exc})") from None
        if not tables and create:
            self._set_journal(journal, timeout)  # kept by the file
            with self.transaction():
                for statement in SCHEMA.split(";"):
                    if statement.strip():
                        self.db.execute(statement)
                # OR IGNORE: another process may have made the same new store just now.
                self.db.execute("INSERT OR IGNORE INTO meta VALUES ('format', ?), ('version', ?)",
                                (FORMAT, str(VERSION)))
                self.db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                self.db.execute(f"PRAGMA user_version = {VERSION}")
        self._check()  # before anything else touches a file that may not be ours
        if not readonly:
            wal = self.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
            # WAL: NORMAL is durable if we are killed; the rollback journal needs FULL for that.
            self.db.execute(f"PRAGMA synchronous={'NORMAL' if wal else 'FULL'}")

    def _set_journal(self, journal: str, timeout: float) -> None:
        """Set a new file's journal mode. SQLite may answer "database is locked" at once,
        without waiting out the busy timeout, while another process makes the same new
        store; so retry until the timeout."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.db.execute(f"PRAGMA journal_mode={journal.upper()}")
                return
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) or time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def _check(self) -> None:
        not_ours = f"{self.path}: an SQLite file but not an rfdan episode store"
        try:
            app, user = (self.db.execute(f"PRAGMA {p}").fetchone()[0]
                         for p in ("application_id", "user_version"))
            if app not in (0, APPLICATION_ID):  # 0: no mark, as in stores older than the mark
                raise RfdanError(f"{not_ours} (application_id {app:#x})")
            meta = dict(self.db.execute("SELECT key, value FROM meta"))
        except sqlite3.DatabaseError as exc:
            raise RfdanError(f"{not_ours} (no meta table)" if "no such table" in str(exc)
                             else f"{self.path}: unreadable episode store ({exc})") from None
        if meta.get("format") != FORMAT:
            raise RfdanError(f"{not_ours} (format {meta.get('format')!r})")
        version = user if app == APPLICATION_ID else meta.get("version")
        if str(version) != str(VERSION):
            raise RfdanError(f"{self.path}: episode store version {version}; this "
                             f"rfdan reads version {VERSION}")

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> EpisodeStore:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    class _Transaction:
        """One transaction; one inside another joins it (an import is one, whole)."""

        def __init__(self, store: EpisodeStore):
            self.store = store

        def __enter__(self) -> None:
            self.store._depth += 1
            if self.store._depth == 1:
                try:
                    self.store.db.execute("BEGIN IMMEDIATE")  # the write lock now, not mid-batch
                except sqlite3.OperationalError as exc:  # read-only, locked past the timeout
                    self.store._depth -= 1
                    raise RfdanError(f"{self.store.path}: cannot write the store ({exc})") from None

        def __exit__(self, kind: Any, value: Any, *rest: Any) -> None:
            # The store's one write guard: whatever SQLite refuses inside a transaction or
            # at its commit (a read-only file, a full disk, a lock held past the timeout)
            # is undone and becomes one line naming the store.
            self.store._depth -= 1
            if self.store._depth > 0:
                return
            failed = value if isinstance(value, sqlite3.Error) else None
            if kind is None:
                try:
                    self.store.db.execute("COMMIT")
                    return
                except sqlite3.Error as exc:
                    failed = exc
            with contextlib.suppress(sqlite3.Error):
                self.store.db.execute("ROLLBACK")
            if failed is not None:
                raise RfdanError(f"{self.store.path}: cannot write the store ({failed}); "
                                 "nothing of this write was kept") from None

    def transaction(self) -> _Transaction:
        return self._Transaction(self)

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
            for collection, shape in {(r[0], (r[2], r[3])) for r in rows}:
                check_collection_name(collection, str(self.path))
                held = self.shape_of(collection)
                if held is not None and held != shape:
                    raise RfdanError(f"{self.path}: collection {collection!r} holds episodes "
                                     f"of {held[0]} steps x {held[1]} bands; these are "
                                     f"{shape[0]} x {shape[1]} (one shape a collection: "
                                     "choose another name)")
            for row, prov in zip(rows, each):
                cursor = self.db.execute(
                    "INSERT INTO episodes (collection, kind, steps, bands, receiver_bands, "
                    "actions, observed, state, probability, provenance, created) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (*row, json.dumps(prov, sort_keys=True), now))
                assert cursor.lastrowid is not None  # an INSERT's row
                ids.append(cursor.lastrowid)
        return ids

    # -- reading -------------------------------------------------------------------------
    @contextlib.contextmanager
    def _reading(self) -> Iterator[None]:
        """What SQLite refuses on a read (a table missing, a damaged page) is one line."""
        try:
            yield
        except sqlite3.DatabaseError as exc:
            raise RfdanError(f"{self.path}: unreadable episode store ({exc})") from None

    def collections(self) -> list[dict[str, Any]]:
        """One summary per (collection, kind): count, shape, id range."""
        with self._reading():
            return self._collections()

    def _collections(self) -> list[dict[str, Any]]:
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
        with self._reading():
            for row in self.db.execute(sql + " ORDER BY id", args):
                yield self._decode(row)

    def episode(self, episode_id: int) -> Episode:
        if not 0 <= episode_id < 2 ** 63:  # SQLite's integers: a bigger id cannot be stored
            raise RfdanError(f"{self.path}: no episode {episode_id}")
        with self._reading():
            row = self.db.execute("SELECT * FROM episodes WHERE id = ?",
                                  (episode_id,)).fetchone()
        if row is None:
            raise RfdanError(f"{self.path}: no episode {episode_id}")
        return self._decode(row)

    def count(self) -> int:
        with self._reading():
            return int(self.db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def shape_of(self, collection: str) -> tuple[int, int] | None:
        """A collection's (steps, bands), or None if it holds nothing yet."""
        with self._reading():
            row = self.db.execute("SELECT steps, bands FROM episodes WHERE collection = ? "
                                  "LIMIT 1", (collection,)).fetchone()
        return None if row is None else (int(row[0]), int(row[1]))

    def states(self, collection: str, kind: str | None = None) -> np.ndarray:
        """``(n, steps, bands)`` uint8: the full states of a collection, in id order."""
        grids = [e.state for e in self.episodes(collection, kind) if e.state is not None]
        if not grids:
            raise RfdanError(f"{self.path}: no full-state episodes in collection {collection!r}")
        return np.stack(grids)

    def _decode(self, row: tuple) -> Episode:
        try:
            return self._decode_row(row)
        except (ValueError, TypeError) as exc:  # a damaged row is not an empty episode
            raise RfdanError(f"{self.path}: episode {row[0]} is corrupt ({exc})") from None

    @staticmethod
    def _decode_row(row: tuple) -> Episode:
        (eid, collection, kind, steps, bands, k, actions, observed, state, probability,
         provenance, _created) = row
        for name, blob, size in (("actions", actions, 2 * steps),
                                 ("probability", probability, 2 * steps * bands)):
            if blob is not None and len(blob) != size:
                raise ValueError(f"{name}: {len(blob)} bytes, needs {size}")
        return Episode(
            int(eid), collection, kind, json.loads(provenance), steps, bands,
            actions=None if actions is None else np.frombuffer(actions, np.int16).astype(np.int64),
            observed=None if observed is None else unpack(observed, (steps, k)),
            state=None if state is None else unpack(state, (steps, bands)),
            probability=None if probability is None else
            np.frombuffer(probability, np.float16).astype(np.float32).reshape(steps, bands))


# -- a grid's stores: each cell writes its own, the client copies them into one -----------
def merge_store(target: EpisodeStore, source: str | Path) -> int:
    """Copy every episode of the store at ``source`` into ``target`` in one transaction,
    replacing the collections of the same names there, and renumbering the provenance keys
    that name an episode of the same store (:data:`ID_KEYS`); returns the count copied.
    A source copied before, unchanged since, is not copied again (0): the copy is marked in
    ``target``'s meta by the source's name and a hash of its bytes."""
    source = Path(source)
    mark = ("merged:" + source.name, hashlib.sha256(source.read_bytes()).hexdigest())
    if target.db.execute("SELECT 1 FROM meta WHERE key = ? AND value = ?", mark).fetchone():
        return 0
    with EpisodeStore(source, readonly=True) as src:
        episodes = list(src.episodes())
    names = sorted({e.collection for e in episodes})
    ids: dict[int, int] = {}
    now = time.time()
    with target.transaction():
        if names:
            target.db.execute(f"DELETE FROM episodes WHERE collection IN "
                              f"({','.join('?' * len(names))})", names)
        for e in episodes:
            provenance = {key: ids.get(value, value) if key in ID_KEYS and
                          isinstance(value, int) else value for key, value in e.provenance.items()}
            k = None if e.observed is None else e.observed.shape[1]
            cursor = target.db.execute(
                "INSERT INTO episodes (collection, kind, steps, bands, receiver_bands, actions, "
                "observed, state, probability, provenance, created) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (e.collection, e.kind, e.steps, e.bands, k,
                 None if e.actions is None else e.actions.astype(np.int16).tobytes(),
                 None if e.observed is None else pack(e.observed),
                 None if e.state is None else pack(e.state),
                 None if e.probability is None else e.probability.astype(np.float16).tobytes(),
                 json.dumps(provenance, sort_keys=True), now))
            assert cursor.lastrowid is not None  # an INSERT's row
            ids[e.id] = cursor.lastrowid
        target.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", mark)
    return len(episodes)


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
            assert e.actions is not None and e.observed is not None  # a partial record's
            row = np.full(e.bands, ".")
            k = e.observed.shape[1]
            row[e.actions[t]:e.actions[t] + k] = np.where(e.observed[t] == 1, "@", "o")
            picture = "".join(row)
        else:
            assert e.state is not None  # a full record's
            picture = "".join(np.where(e.state[t] == 1, "#", "."))
            if e.probability is not None:
                picture += "  " + "".join(np.array(list(".:+#"))[
                    np.digitize(e.probability[t], [0.1, 0.5, 0.9])])
        lines.append(f"{t:>4}  {picture}")
    return "\n".join(lines)
