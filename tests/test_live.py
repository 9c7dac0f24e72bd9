"""Live progress: the board's lines, and events from another process over the channel."""

import subprocess
import sys
import threading

from pytest_wmrobust.live import Board, Server


def event(kind, task, condition=None, computed=True):
    return {"model": "dinowm", "kind": kind, "condition": condition, "task": task, "of": 2, "computed": computed}


def test_the_board_counts_unique_episodes_and_says_when_a_condition_is_done():
    lines = []
    board = Board(total=4, write=lines.append, every=0.5)
    board.update(event("clean", "t0"))
    board.update(event("clean", "t0"))  # the same episode from a second worker: counted once
    board.update(event("clean", "t1"))
    board.update(event("degraded", "t0", "low_light"))
    board.update(event("degraded", "t1", "low_light", computed=False))
    assert len(board.done) == 4 and board.fresh == 3
    assert lines[0].startswith("wmrobust: 2/4 episodes (50%)") and "left" in lines[0]
    assert lines[-1].startswith("wmrobust: 4/4 episodes (100%), low_light 2/2 done") and "left" not in lines[-1]


def test_a_condition_run_on_a_subset_corrects_the_total():
    """The cube suite degrades only the clean-solved tasks: its first episode shrinks the total."""
    lines = []
    board = Board(total=2 * (1 + 1), write=lines.append, every=0.01, tasks=2)  # 2 tasks, clean + one condition
    board.update(event("clean", "t0"))
    board.update(event("clean", "t1"))
    board.update(event("degraded", "t0", "low_light") | {"of": 1})  # only t0 was solved clean
    assert board.total == 3 and lines[-1].startswith("wmrobust: 3/3 episodes (100%), low_light 1/1 done")


def test_events_from_another_process_reach_the_board_over_the_channel():
    got = threading.Event()
    lines = []

    def write(line):
        lines.append(line)
        if "3/3" in line:
            got.set()

    server = Server(Board(total=3, write=write, every=0.01))
    try:
        code = (
            "import sys; from pytest_wmrobust.live import Sender\n"
            f"send = Sender(({server.address[0]!r}, {server.address[1]!r}))\n"
            "for t in ('t0', 't1', 't2'):\n"
            "    send({'model': 'm', 'kind': 'clean', 'condition': None, 'task': t, 'of': 3, 'computed': True})\n"
            "assert not send.failed\n"
        )
        subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
        assert got.wait(30), lines
    finally:
        server.close()
    assert [line.split(" episodes")[0] for line in lines] == ["wmrobust: 1/3", "wmrobust: 2/3", "wmrobust: 3/3"]


def test_a_sender_that_cannot_reach_the_controller_gives_up_quietly():
    from pytest_wmrobust.live import Sender

    send = Sender(("/nonexistent/wmrobust.sock", "00" * 16))
    send(event("clean", "t0"))
    assert send.failed
