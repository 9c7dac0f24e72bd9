"""Atomic writes: single files, and report folders swapped in as a set."""

import json

import pytest

from pytest_wmrobust import atomic, report, report_files


def test_write_text_atomic_replaces_whole_files(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    atomic.write_text_atomic(path, "one")
    atomic.write_text_atomic(path, "two")
    assert path.read_text() == "two" and [p.name for p in path.parent.iterdir()] == ["a.txt"]


def test_a_failing_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "a.txt"
    atomic.write_text_atomic(path, "old")

    def boom(f):
        f.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic.write_atomic(path, boom)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_folder_swap_replaces_the_set_and_keeps_foreign_files(tmp_path):
    folder = tmp_path / "out"
    atomic.write_folder_atomic(folder, {"report.json": b"1", "frontier-a.png": b"a"})
    (folder / "notes.txt").write_text("mine")
    atomic.write_folder_atomic(folder, {"report.json": b"2"}, keep=lambda name: name == "notes.txt")
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", "report.json"]  # no stale plot of the old run
    assert (folder / "report.json").read_text() == "2" and (folder / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folders left behind


MINIMAL = {
    "schema": report.SCHEMA,
    "version": report.SCHEMA_VERSION,
    "model": {"spec": "dinowm", "digest": "x"},
    "env": "scene-drawer",
    "seed": 0,
    "planner": {},
    "profile": "cpu",
    "conditions": {},
    "frontier": [],
    "fuzz": [],
    "directional": [],
    "recovery": [],
    "transitions": {},
    "checks": [],
}


def test_an_interrupted_report_never_replaces_a_complete_one(tmp_path, monkeypatch):
    monkeypatch.setattr(report_files, "markdown", lambda r: "md")
    monkeypatch.setattr(report_files, "html", lambda r, pngs, images: "html")
    folder = tmp_path / "out"
    assert report_files.write_reports(MINIMAL | {"interrupted": False, "seed": 1}, folder) == folder
    partial = report_files.write_reports(MINIMAL | {"interrupted": True, "seed": 2}, folder)
    assert partial == tmp_path / "out.interrupted"
    assert json.loads((folder / "report.json").read_text())["seed"] == 1
    assert json.loads((partial / "report.json").read_text())["interrupted"] is True
    fresh = tmp_path / "fresh"  # with no complete report there, the partial one goes in place, marked
    assert report_files.write_reports(MINIMAL | {"interrupted": True}, fresh) == fresh
