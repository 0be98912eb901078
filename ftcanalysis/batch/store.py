"""The results store of a sweep: SQLite, one row per (case, seed, controller) (layer L7).

Rows are committed chunk by chunk in one transaction each, so a killed sweep leaves only whole
chunks; the primary key makes a duplicate row an error, never a silent second copy. The sweep's
digest is stored with the rows: ``--resume`` refuses a store made by another sweep.
"""

import csv
import io
import os
import sqlite3

from ..metrics import METRIC_NAMES

__all__ = ["ResultStore", "StoreError", "store_columns", "store_lock"]


class StoreError(Exception):
    """The store cannot be used for this sweep (one-line message)."""


def _column(key):
    return '"' + key.replace('"', '""') + '"'


def _csv_safe(value):
    """A string cell that a spreadsheet would run as a formula gets a leading apostrophe (the
    OWASP rule for CSV injection); numbers are written as they are."""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value


def store_columns(spec):
    """The columns of a sweep's results, declared once, in row order: the same names in
    ``results.csv`` and in the store (quoted there: ``"case"``, ``"faults.rho[1]"``).

    Returns
    -------
    list of (str, str)
        ``(name, SQLite type)``. Axis columns are named by their scenario key; no key can be
        one of the fixed names (``seed`` is not an axis, the others are not scenario keys).
    """
    return ([("case", "INTEGER NOT NULL")]
            + [(key, "") for key in spec.axis_keys]
            + [("controller", "TEXT NOT NULL"), ("seed", "INTEGER NOT NULL"),
               ("status", "TEXT NOT NULL"), ("t_end", "REAL")]
            + [(m, "REAL") for m in METRIC_NAMES])


class ResultStore:
    """SQLite file of a sweep's results.

    Parameters
    ----------
    path : str
    spec : SweepSpec
    create : bool
        Start a new store (the file must not exist) instead of opening one to resume.
    lock : file, optional
        The store's lock (:func:`store_lock`) when the caller holds it already.
    """

    def __init__(self, path, spec, create, lock=None):
        self.path, self.spec = path, spec
        exists = os.path.exists(path)
        if create and exists:
            raise StoreError(f"{path}: exists; use --resume to finish that sweep or --force "
                             "to start again")
        if not create and not exists:
            raise StoreError(f"{path}: no results store to resume")
        self._declared = store_columns(spec)
        #: names of the columns, in row order
        self.columns = [name for name, _ in self._declared]
        self._lock = lock or store_lock(path)
        try:
            self.db = sqlite3.connect(path, isolation_level=None)
            try:
                self.db.execute("PRAGMA journal_mode=WAL")
                self.db.execute("PRAGMA synchronous=NORMAL")
                if create:
                    self._create()
                else:
                    self._check_digest()
            except sqlite3.DatabaseError as exc:
                self.db.close()
                raise StoreError(f"{path}: not a results store ({exc})") from None
            except BaseException:
                self.db.close()
                raise
        except BaseException:
            self._lock.close()
            raise

    def _create(self):
        cols = ", ".join([f"{_column(name)} {kind}".rstrip() for name, kind in self._declared]
                         + ['PRIMARY KEY ("case", seed, controller)'])
        with self.db:
            self.db.execute("BEGIN")
            self.db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            self.db.execute(f"CREATE TABLE runs ({cols})")
            self.db.executemany("INSERT INTO meta VALUES (?, ?)",
                                [("digest", self.spec.digest()), ("name", self.spec.name),
                                 ("sweep", self.spec.text), *_provenance().items()])

    def _check_digest(self):
        try:
            row = self.db.execute("SELECT value FROM meta WHERE key = 'digest'").fetchone()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not a results store ({exc})") from None
        meta = dict(self.db.execute("SELECT key, value FROM meta"))
        mine = _provenance()
        if any(meta.get(k) != v for k, v in mine.items()):
            raise StoreError(f"{self.path}: written by another version of ftcanalysis "
                             f"({meta.get('version', 'unknown')}, source "
                             f"{meta.get('source', 'unknown')[:12]}; this is {mine['version']}, "
                             f"source {mine['source'][:12]}): its rows would mix with this "
                             "version's; use --force to start again")
        if row is None or row[0] != self.spec.digest():
            raise StoreError(f"{self.path}: made by a different sweep (its file, base or axes "
                             "changed); use --force to start again")

    def done(self):
        """Set of ``(case, seed, controller)`` already stored."""
        return set(self.db.execute('SELECT "case", seed, controller FROM runs'))

    def add(self, rows):
        """Commit a chunk of rows (tuples in :attr:`columns` order) in one transaction."""
        marks = ", ".join("?" * len(self.columns))
        try:
            self.db.execute("BEGIN IMMEDIATE")
            try:
                self.db.executemany(f"INSERT INTO runs VALUES ({marks})", rows)
                self.db.execute("COMMIT")
            except BaseException:
                self._rollback()
                raise
        except sqlite3.IntegrityError as exc:
            raise StoreError(f"{self.path}: a run is stored twice ({exc})") from None
        except sqlite3.Error as exc:
            # disk full, I/O error, a lost file: the cause, not a failed rollback, is what the
            # user needs; the store keeps every committed chunk
            raise StoreError(f"{self.path}: cannot write the results ({exc}); the store keeps "
                             "every finished chunk (--resume continues)") from None

    def _rollback(self):
        try:
            if self.db.in_transaction:
                self.db.execute("ROLLBACK")
        except sqlite3.Error:
            pass            # SQLite rolled back by itself (e.g. on a full disk)

    def rows(self):
        """Every row, in (case, seed, controller order of the sweep) order, as tuples."""
        order = {c: i for i, c in enumerate(self.spec.controllers)}
        case, seed, ctrl = (self.columns.index(c) for c in ("case", "seed", "controller"))
        rows = list(self.db.execute("SELECT * FROM runs"))
        rows.sort(key=lambda r: (r[case], r[seed], order.get(r[ctrl], len(order))))
        return rows

    def csv_text(self, rows):
        """``rows`` (from :meth:`rows`) as CSV: case, axis values, controller, seed, status,
        t_end, flat metrics (:func:`store_columns`; empty cells where a value is missing)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([_csv_safe(name) for name, _ in self._declared])
        for r in rows:
            w.writerow(["" if v is None else _csv_safe(v) for v in r])
        return buf.getvalue()

    def close(self):
        self.db.close()
        self._lock.close()


def _provenance():
    """What wrote a store: the package version and the hash of its sources."""
    from .. import __version__
    from .._cache import source_hash

    return {"version": __version__, "source": source_hash()}


def store_lock(path):
    """An exclusive lock on ``path``'s sweep (a ``.lock`` file beside it), or StoreError."""
    import fcntl

    fh = open(path + "-lock", "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise StoreError(f"{path}: in use by another running sweep (wait for it to end, or "
                         "choose another --out)") from None
    return fh
