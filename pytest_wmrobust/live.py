"""Live progress of a run on the reporting process: episodes done of total, the current condition, time left.

A condition's first stage test runs for minutes, so test reports are too rare
to show progress. Each finished episode (a task's clean run, or one condition
on one task) is an event instead. Without xdist the session hands it to the
board directly; xdist workers send it over a ``multiprocessing.connection``
channel whose address the controller gives them in ``workerinput`` (xdist's
``pytest_configure_node`` hook). The controller's reader threads block on the
channel: no polling. Progress is best effort: a worker that cannot reach the
controller (``--tx ssh=...`` on another machine) runs on without it.
"""

from __future__ import annotations

import os
import secrets
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Client, Connection, Listener
from typing import TYPE_CHECKING

import pytest

from .progress import _duration

if TYPE_CHECKING:
    from xdist.workermanage import WorkerController

ENV_KEY = "wmrobust_progress"  # workerinput key: (address, authkey hex)


class Board:
    """Counts unique finished episodes and writes a progress line at most every ``every`` of the total or condition.

    ``total`` assumes every condition runs on ``tasks`` tasks; a condition run on fewer (the cube suite's clean-solved
    subset) corrects it when its first episode arrives.
    """

    def __init__(self, total: int, write: Callable[[str], None], every: float = 0.05, tasks: int | None = None) -> None:
        self.total, self.write, self.every, self.tasks = total, write, every, tasks
        self.done: set[tuple] = set()
        self.fresh = 0  # episodes computed in this run (not read from the cache): what the rate is measured on
        self.per_condition: dict[str, list[int]] = {}  # condition key -> [done, of]
        self.start = time.monotonic()
        self._last_shown = 0
        self._lock = threading.Lock()

    def update(self, event: dict) -> None:
        """One finished episode: ``{"model", "kind": "clean"|"degraded", "condition", "task", "of", "computed"}``."""
        with self._lock:
            unit = (event["model"], event["kind"], event.get("condition"), event["task"])
            if unit in self.done:
                return
            self.done.add(unit)
            self.fresh += bool(event.get("computed"))
            line = None
            if event["kind"] == "degraded":
                key = f"{event['model']}/{event['condition']}"
                if key not in self.per_condition:
                    of = int(event.get("of") or 0)
                    self.per_condition[key] = [0, of]
                    if self.tasks is not None and 0 < of < self.tasks:
                        self.total -= self.tasks - of
                counts = self.per_condition[key]
                counts[0] += 1
                finished = counts[0] >= counts[1] > 0
                if finished or len(self.done) - self._last_shown >= max(1, int(self.total * self.every)):
                    line = self.line(key)
            elif len(self.done) - self._last_shown >= max(1, int(self.total * self.every)):
                line = self.line()
            if line is not None:
                self._last_shown = len(self.done)
                self.write(line)

    def line(self, current: str | None = None) -> str:
        """``wmrobust: 120/550 episodes (22%), low_light 12/50, 7m12s elapsed, about 25m left``."""
        done, elapsed = len(self.done), time.monotonic() - self.start
        left = (self.total - done) * elapsed / self.fresh if self.fresh else None
        text = f"wmrobust: {done}/{self.total} episodes ({done / max(1, self.total):.0%})"
        if current is not None:
            d, of = self.per_condition[current]
            text += f", {current.split('/', 1)[1] if current.count('/') else current} {d}/{of}"
            text += " done" if d >= of else ""
        text += f", {_duration(elapsed)} elapsed"
        return text + (f", about {_duration(left)} left" if left is not None and done < self.total else "")


class Server:
    """The controller's end: accepts worker connections and feeds their events to ``board`` from reader threads."""

    def __init__(self, board: Board) -> None:
        self.board = board
        self.authkey = secrets.token_bytes(16)
        family = "AF_UNIX" if hasattr(os, "fork") else "AF_INET"
        self.listener = Listener(family=family, authkey=self.authkey)
        self.closed = False
        threading.Thread(target=self._accept, name="wmrobust-progress", daemon=True).start()

    @property
    def address(self) -> tuple[str | tuple[str, int], str]:
        """What a worker needs to connect: the listener's address and the shared key (hex)."""
        return self.listener.address, self.authkey.hex()

    def _accept(self) -> None:
        while not self.closed:
            try:
                conn = self.listener.accept()
            except (OSError, EOFError):  # closed, or a peer that failed the handshake
                if self.closed:
                    return
                continue
            threading.Thread(target=self._read, args=(conn,), daemon=True).start()

    def _read(self, conn: Connection) -> None:
        with conn:
            while True:
                try:
                    event = conn.recv()
                except (EOFError, OSError):
                    return
                if isinstance(event, dict):
                    self.board.update(event)

    def close(self) -> None:
        self.closed = True
        self.listener.close()


class Sender:
    """A worker's end: sends events to the controller; gives up quietly if the channel cannot be used."""

    def __init__(self, address: tuple[str | tuple[str, int] | list, str]) -> None:
        """``address``: the controller's ``Server.address`` (a tuple may arrive as a list over execnet)."""
        self.address = address
        self.conn: Connection | None = None
        self.failed = False

    def __call__(self, event: dict) -> None:
        if self.failed:
            return
        try:
            if self.conn is None:
                where, key = self.address
                place = where if isinstance(where, str) else (str(where[0]), int(where[1]))
                self.conn = Client(place, authkey=bytes.fromhex(key))
            self.conn.send(event)
        except (OSError, EOFError, ValueError):
            self.failed = True  # progress is best effort: the run goes on without it


class LiveProgress:
    """The plugin part: a board on the reporting process, fed in-process or, under xdist, over the channel."""

    def __init__(self, config: pytest.Config, total: int, tasks: int | None = None) -> None:
        self.config = config
        self.board = Board(total, self._write, tasks=tasks)
        self.server: Server | None = None

    def _write(self, line: str) -> None:
        """To the terminal, past output capture (a test may be running in this process), as live logging does."""
        reporter = self.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is None:
            return
        capture = self.config.pluginmanager.get_plugin("capturemanager")
        if capture is None:
            reporter.write_line(line)
            return
        with capture.global_and_fixture_disabled():
            reporter.write_line(line)

    @pytest.hookimpl(optionalhook=True)  # only xdist defines this hook
    def pytest_configure_node(self, node: WorkerController) -> None:
        if self.server is None:
            self.server = Server(self.board)
        node.workerinput[ENV_KEY] = self.server.address

    def pytest_unconfigure(self) -> None:
        if self.server is not None:
            self.server.close()
