"""The run cache: results computed once and reused by every condition, worker and later run.

Three kinds live under ``<cache>/``: ``clean/`` (the paired design's clean
episodes, one per task), ``degraded/`` (one condition's episode and Stages 1-3
on one task) and ``d_step/`` (a model's step scale on a task set).
An entry is a JSON file named by the sha256 of everything that determines it
(model digest, task set, seed, planner, numeric stack, ...). It carries its
schema version and a digest of its own content; an entry that does not parse,
is of another schema, answers other key fields, fails its digest or its shape
check is recomputed (and counted as rejected), never trusted and never fatal.
Writes are atomic, under a per-key file lock so two xdist workers never compute
the same entry twice; a read-only cache still serves what it holds.
``get_all`` leaves an entry another worker is computing to it and takes the
next, so two workers on one condition split its tasks instead of queueing.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import cast

from filelock import FileLock, Timeout

from .atomic import write_text_atomic

SCHEMA = 2
LOCK_TIMEOUT_S = 3600.0  # longer than any one entry takes to compute; past it, compute without the lock


def _digest(fields: dict, value: dict) -> str:
    return hashlib.sha256(json.dumps({"fields": fields, "value": value}, sort_keys=True).encode()).hexdigest()


class RunCache:
    """Memory, then disk, then compute, for one kind of entry; counts computed, reused and rejected entries."""

    def __init__(self, root: Path, kind: str) -> None:
        self.root = root / kind
        self.kind = kind
        with contextlib.suppress(OSError):  # a read-only or unusable cache: reads may still work, writes are skipped
            self.root.mkdir(parents=True, exist_ok=True)
        self.memory: dict[str, dict] = {}
        self.computed = 0
        self.reused = 0
        self.rejected: dict[str, str] = {}  # key -> why its entry on disk was not trusted
        self.unwritable: dict[str, str] = {}  # key -> why its entry could not be stored

    def key(self, fields: dict) -> str:
        return hashlib.sha256(
            json.dumps({"schema": SCHEMA, "kind": self.kind, **fields}, sort_keys=True).encode()
        ).hexdigest()

    def get(self, fields: dict, compute: Callable[[], dict], valid: Callable[[dict], bool]) -> dict:
        """The value for ``fields``: a trusted entry if one exists, else ``compute()``, stored for next time."""
        value = self._get(fields, compute, valid, wait=True)
        assert value is not None  # (waiting never gives up on a busy entry)
        return value

    def get_all(
        self,
        jobs: Sequence[tuple[dict, Callable[[], dict], Callable[[dict], bool]]],
        done: Callable[[int, bool], None] | None = None,
    ) -> list[dict]:
        """``get`` for each ``(fields, compute, valid)``; entries busy in another process are read once it is done.

        ``done(index, computed)`` is told of each value as soon as it is there (``computed``: by this call).
        """

        def one(i: int, wait: bool) -> dict | None:
            before = self.computed
            value = self._get(*jobs[i], wait=wait)
            if value is not None and done is not None:
                done(i, self.computed > before)
            return value

        values = [one(i, wait=False) for i in range(len(jobs))]
        # waiting for a busy entry's lock, _get always gives the value (computed there if its owner failed)
        return [v if v is not None else cast(dict, one(i, wait=True)) for i, v in enumerate(values)]

    def _get(self, fields: dict, compute: Callable[[], dict], valid: Callable[[dict], bool], wait: bool) -> dict | None:
        """The value, or None when ``wait`` is off and another process holds the entry's lock (it is computing it)."""
        key = self.key(fields)
        if key in self.memory:
            self.reused += 1
            return self.memory[key]
        path = self.root / f"{key}.json"
        value = self._read(key, path, fields, valid)  # writes are atomic, so a lock-free read sees a whole file or none
        if value is None:
            lock = FileLock(str(self.root / f"{key}.lock"), timeout=LOCK_TIMEOUT_S if wait else 0)
            held = True
            try:
                lock.acquire()
            except Timeout:
                if not wait:
                    return None
                held = False
            except OSError:
                held = False  # an unwritable cache: compute without the lock
            try:
                value = self._read(key, path, fields, valid) if held else None  # computed meanwhile?
                if value is None:
                    value = compute()
                    self.computed += 1
                    self._write(key, path, fields, value)
                else:
                    self.reused += 1
            finally:
                if held:
                    lock.release()
        else:
            self.reused += 1
        self.memory[key] = value
        return value

    def _read(self, key: str, path: Path, fields: dict, valid: Callable[[dict], bool]) -> dict | None:
        try:
            blob = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            why = f"unreadable ({type(err).__name__})"
        else:
            why = self._unusable(blob, fields, valid)
        if why:
            self._reject(key, why)
            return None
        return blob["value"]

    @staticmethod
    def _unusable(blob: object, fields: dict, valid: Callable[[dict], bool]) -> str:
        """Why a read entry cannot be used ("" when it can)."""
        if not isinstance(blob, dict) or blob.get("schema") != SCHEMA:
            return f"schema {blob.get('schema') if isinstance(blob, dict) else None!r}, not {SCHEMA}"
        value = blob.get("value")
        if blob.get("fields") != fields:
            return "key fields differ"
        if not isinstance(value, dict) or blob.get("sha256") != _digest(fields, value):
            return "content does not match its digest"
        try:
            ok = valid(value)
        except (KeyError, TypeError, ValueError):
            ok = False
        return "" if ok else "missing or mistyped values"

    def _reject(self, key: str, why: str) -> None:
        """Note why the entry at ``key`` is not used (the first reason), so the report can say it."""
        self.rejected.setdefault(key, why)

    def _write(self, key: str, path: Path, fields: dict, value: dict) -> None:
        blob = {"schema": SCHEMA, "kind": self.kind, "fields": fields, "value": value, "sha256": _digest(fields, value)}
        try:
            write_text_atomic(path, json.dumps(blob))
        except OSError as err:
            self.unwritable[key] = err.strerror or str(err)
