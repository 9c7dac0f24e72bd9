"""The run cache: entries reused across runs, never trusted when edited, broken or of another schema."""

import json
import os

import pytest

from pytest_wmrobust.cache import RunCache

FIELDS = {"model_digest": "abc", "task": "scene-drawer-000", "seed": 0}


def valid(value):
    return isinstance(value["success"], bool) and isinstance(value["error_mm"], float)


def counting():
    calls = []

    def compute():
        calls.append(1)
        return {"success": True, "error_mm": 12.5}

    return compute, calls


def entry_path(cache):
    return cache.root / f"{cache.key(FIELDS)}.json"


def test_computed_once_then_reused_from_memory_and_disk(tmp_path):
    compute, calls = counting()
    first = RunCache(tmp_path, "clean")
    assert first.get(FIELDS, compute, valid) == first.get(FIELDS, compute, valid) == {"success": True, "error_mm": 12.5}
    second = RunCache(tmp_path, "clean")
    second.get(FIELDS, compute, valid)
    assert len(calls) == 1 and (first.computed, first.reused, second.computed, second.reused) == (1, 1, 0, 1)
    assert not second.rejected


@pytest.mark.parametrize(
    "tamper, why",
    [
        (lambda blob: blob["value"].update(error_mm=1.0), "content does not match its digest"),
        (lambda blob: blob.update(schema=1), "schema 1, not 2"),
        (lambda blob: blob["fields"].update(seed=5), "key fields differ"),
    ],
)
def test_an_edited_entry_is_recomputed_and_said(tmp_path, tamper, why):
    compute, calls = counting()
    RunCache(tmp_path, "clean").get(FIELDS, compute, valid)
    cache = RunCache(tmp_path, "clean")
    blob = json.loads(entry_path(cache).read_text())
    tamper(blob)
    entry_path(cache).write_text(json.dumps(blob))
    assert cache.get(FIELDS, compute, valid)["error_mm"] == 12.5
    assert len(calls) == 2 and list(cache.rejected.values()) == [why]
    assert RunCache(tmp_path, "clean").get(FIELDS, compute, valid) and len(calls) == 2  # the rewrite is trusted again


def test_wrong_types_with_a_matching_digest_are_recomputed(tmp_path):
    """An entry written by other code (right digest, wrong shape) is not trusted either, and is never fatal."""
    from pytest_wmrobust.cache import SCHEMA, _digest

    cache = RunCache(tmp_path, "clean")
    value = {"success": "yes"}
    entry_path(cache).write_text(
        json.dumps({"schema": SCHEMA, "fields": FIELDS, "value": value, "sha256": _digest(FIELDS, value)})
    )
    compute, calls = counting()
    assert cache.get(FIELDS, compute, valid)["success"] is True and len(calls) == 1
    assert list(cache.rejected.values()) == ["missing or mistyped values"]


def test_garbage_and_a_folder_in_place_of_an_entry_are_not_fatal(tmp_path):
    compute, calls = counting()
    cache = RunCache(tmp_path, "clean")
    entry_path(cache).write_bytes(b"\xff\x00 not json")
    assert cache.get(FIELDS, compute, valid)["success"] is True
    other = RunCache(tmp_path, "clean2")
    entry_path(other).mkdir()
    assert other.get(FIELDS, compute, valid)["success"] is True  # computed, could not be stored: said, not fatal
    assert other.rejected and other.unwritable and len(calls) == 2  # each entry computed once


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_cache_serves_reads(tmp_path):
    compute, calls = counting()
    RunCache(tmp_path, "clean").get(FIELDS, compute, valid)
    (tmp_path / "clean").chmod(0o555)
    try:
        cache = RunCache(tmp_path, "clean")
        assert cache.get(FIELDS, compute, valid) and len(calls) == 1 and cache.reused == 1
    finally:
        (tmp_path / "clean").chmod(0o755)


def test_a_cache_root_that_cannot_be_made_still_computes(tmp_path):
    (tmp_path / "file").write_text("x")
    compute, calls = counting()
    cache = RunCache(tmp_path / "file", "clean")  # the root is under a plain file
    assert cache.get(FIELDS, compute, valid)["success"] is True and cache.unwritable and len(calls) == 1


def test_get_all_leaves_a_busy_entry_to_its_owner_and_reads_it_when_done(tmp_path):
    """Two workers on one condition split its tasks: an entry whose lock another process holds is skipped, then read."""
    import subprocess
    import sys
    import textwrap
    import time

    from filelock import FileLock

    cache = RunCache(tmp_path, "degraded")
    fields = [FIELDS | {"task": f"scene-drawer-00{i}"} for i in range(3)]
    lock = FileLock(str(cache.root / f"{cache.key(fields[1])}.lock"))
    owner = textwrap.dedent(f"""
        import time
        from filelock import FileLock
        from pathlib import Path
        from pytest_wmrobust.cache import RunCache
        lock = FileLock({str(lock.lock_file)!r}); lock.acquire()
        Path({str(tmp_path / "held")!r}).touch()
        time.sleep(2)
        RunCache(Path({str(tmp_path)!r}), "degraded")._write({cache.key(fields[1])!r},
            Path({str(entry_path(cache).parent / (cache.key(fields[1]) + ".json"))!r}), {fields[1]!r},
            {{"success": False, "error_mm": 99.0}})
        lock.release()
    """)
    proc = subprocess.Popen([sys.executable, "-c", owner])
    try:
        while not (tmp_path / "held").exists():
            assert proc.poll() is None, "the lock owner ended early"
            time.sleep(0.05)
        order = []

        def job(i):
            return fields[i], lambda: order.append(i) or {"success": True, "error_mm": float(i)}, valid

        values = cache.get_all([job(0), job(1), job(2)])
    finally:
        proc.wait(timeout=30)
    assert order == [0, 2]  # the busy entry was not computed a second time
    assert values == [
        {"success": True, "error_mm": 0.0},
        {"success": False, "error_mm": 99.0},
        {"success": True, "error_mm": 2.0},
    ]
    assert (cache.computed, cache.reused) == (2, 1)
