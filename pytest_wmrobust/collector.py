"""Gathers stage results and checks from tests (and xdist workers) and hands them to the report.

Results travel on test reports (``report.wmrobust``), which xdist forwards to
the controller; each worker's clean-run counts travel in ``workeroutput``.
The controller alone prints the table and writes the report files.
"""

from __future__ import annotations

from collections.abc import Generator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from .run_state import RUN, RunState

if TYPE_CHECKING:
    from xdist.workermanage import WorkerController

    from .gate import Comparison, Rule

RUN_KINDS = ("clean", "degraded")  # the run cache's episode kinds, counted in the report


class Collector:
    """Registered as a plugin object in active runs only."""

    def __init__(self, config: pytest.Config) -> None:
        self.config = config
        self.state: RunState = config.stash[RUN.state]
        self.results: dict[str, dict] = {}
        self.checks: list[dict] = []
        self.frames: dict[str, dict] = {}  # condition key -> its worst task's first-call window (task, why, png)
        self.findings: dict[str, list[dict]] = {}  # fuzz failures, directional reversals, breaking points
        self.runs: dict[str, dict] = {}  # per model: digest, planner, d_step, ...
        # per run-cache kind (clean, degraded): episodes computed, reused and rejected, over every process
        self.episodes: dict[str, dict] = {kind: {"computed": 0, "reused": 0, "rejected": 0} for kind in RUN_KINDS}
        self._sent: set[str] = set()
        self.is_worker = hasattr(config, "workerinput")
        self.comparisons: list[Comparison] = []
        self.gate_error: str | None = None  # why the gate failed without (or before) comparing
        self.gate_notes: list[str] = []  # models and conditions on one side only
        self.interrupted = False
        # where the report went (``DIR.interrupted`` for a partial run beside a complete one)
        self.report_folder: Path | None = None

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_makereport(
        self, item: pytest.Item, call: pytest.CallInfo[None]
    ) -> Generator[None, pytest.TestReport, pytest.TestReport]:
        report = yield
        if call.when != "call":
            return report
        if call.excinfo is not None and self.config.option.tbstyle == "auto":
            from .checks import StageFailure

            if call.excinfo.errisinstance(StageFailure):  # the verdict is the whole story (--tb=long shows more)
                report.longrepr = str(call.excinfo.value)
        payload: dict = {}
        check = item.stash.get(RUN.checks, None)
        if check is not None:
            payload["check"] = check | {"test": item.nodeid}
            session = self.state.session_for(check["model"])
            memo = (check["condition"], check["clean_solved_only"])
            if check["key"] not in self._sent and memo in session.results:
                self._sent.add(check["key"])
                payload["result"] = session.results[memo].to_dict()
                payload["frames"] = session.results[memo].frames
            payload["run"] = session.report_fields()
        findings = item.stash.get(RUN.findings, None)
        if findings:
            payload["findings"] = findings
            payload["run"] = self.state.session.report_fields()
        if payload:
            report.wmrobust = payload  # type: ignore[attr-defined]  # an extra report attribute: xdist forwards it
        return report

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        payload = getattr(report, "wmrobust", None)
        if not payload or self.is_worker:
            return
        if "check" in payload:
            self.checks.append(payload["check"])
        if "result" in payload:
            key = payload["check"]["key"]
            first = key not in self.results  # each xdist worker sends a condition's result once: tell hooks once
            self.results[key] = payload["result"]
            if first:
                self.config.hook.pytest_wmrobust_condition_result(config=self.config, key=key, result=payload["result"])
        if payload.get("frames"):
            self.frames[payload["check"]["key"]] = payload["frames"]
        for section, finding in payload.get("findings", []):
            self.findings.setdefault(section, []).append(finding)
        if "run" in payload:
            self.runs[payload["run"]["model"]] = payload["run"]

    def _run_gate(self, baseline: dict, rules: list[Rule]) -> bool:
        """Compare with the baseline; True when the gate fails (a regression, or nothing comparable)."""
        from . import gate

        if not self.results:
            self.gate_error = "release gate: this run measured no condition, so there is nothing to compare"
            return True
        current = self.report()
        differ = gate.mismatches(current, baseline)
        if differ and not self.state.settings.compare_force:
            self.gate_error = f"baseline ran other settings: {'; '.join(differ)} (--wm-compare-force to compare anyway)"
            return True
        self.gate_notes = gate.one_sided(current, baseline)
        try:
            self.comparisons = gate.compare(current, baseline, rules)
        except gate.GateError as err:
            self.gate_error = str(err)
            return True
        return any(c.regressed for c in self.comparisons)

    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        """Workers hand over their cache counts; the controller gates, sets the exit status and writes the report."""
        counts = self._own_run_counts()
        if self.is_worker:
            self.config.workeroutput["wmrobust_runs"] = counts  # type: ignore[attr-defined]  # xdist's, on workers
            return
        self._add_run_counts(counts)
        self.interrupted = exitstatus == pytest.ExitCode.INTERRUPTED
        gate = None if self.interrupted else self.state.gate
        if gate is not None and self._run_gate(*gate) and session.exitstatus == pytest.ExitCode.OK:
            session.exitstatus = pytest.ExitCode.TESTS_FAILED  # the gate's verdict, as syrupy sets its own
        if self.state.settings.report is not None and self.has_results:
            from .report_files import write_reports

            images = {key: f["png"] for key, f in self.frames.items()}
            self.report_folder = write_reports(self.report(), self.state.settings.report, images)

    @pytest.hookimpl(optionalhook=True)
    def pytest_testnodedown(self, node: WorkerController, error: object) -> None:
        counts = getattr(node, "workeroutput", {}).get("wmrobust_runs")
        if counts:
            self._add_run_counts(counts)

    def pytest_terminal_summary(self, terminalreporter: pytest.TerminalReporter) -> None:
        if self.is_worker:
            return
        if self.has_results:
            from .report_text import terminal_table

            terminalreporter.write_sep("=", "wmrobust: stage-wise sensing robustness")
            terminalreporter.write_line(terminal_table(self.report()))
        if self.state.gate is not None and not self.interrupted:
            from .gate import table

            regressed = any(c.regressed for c in self.comparisons) or self.gate_error
            terminalreporter.write_sep("=", "wmrobust: release gate", red=bool(regressed), green=not regressed)
            terminalreporter.write_line(
                self.gate_error or table(self.comparisons, str(self.state.settings.compare), self.gate_notes)
            )
        if self.report_folder is not None and self.report_folder != self.state.settings.report:
            terminalreporter.write_line(
                f"wmrobust: run interrupted; its partial report is in {self.report_folder} "
                f"(the complete report in {self.state.settings.report} is kept)",
                yellow=True,
            )

    def report(self) -> dict:
        """The report of what was gathered so far (``report.build_report``), with what hooks add to it."""
        from .report import Gathered, build_report

        state = self.state
        gate = None
        if state.gate is not None:
            gate = {
                "baseline": str(state.settings.compare),
                "error": self.gate_error,
                "comparisons": [
                    {
                        "condition": c.condition,
                        "rule": str(c.rule),
                        "baseline": c.baseline,
                        "current": c.current,
                        "regressed": c.regressed,
                    }
                    for c in self.comparisons
                ],
            }
        report = build_report(
            Gathered(
                state.settings,
                state.thresholds,
                state.drift,
                self.results,
                self.checks,
                self.frames,
                self.findings,
                self.runs,
                self.episodes,
                self.interrupted,
                gate,
            )
        )
        extensions: dict = {}
        for added in self.config.hook.pytest_wmrobust_report(config=self.config, report=report):
            extensions |= added or {}
        if extensions:
            report["extensions"] = extensions
        return report

    @property
    def has_results(self) -> bool:
        return bool(self.results or self.findings)

    def _own_run_counts(self) -> dict:
        """Episodes this process computed, reused and rejected, per run-cache kind (clean, degraded)."""
        counts = {kind: {"computed": 0, "reused": 0, "rejected": 0} for kind in RUN_KINDS}
        for session in self.state.sessions.values():  # only the sessions this process built
            for kind in RUN_KINDS:
                cache = session.__dict__.get(f"{kind}_cache")
                if cache is not None:
                    counts[kind]["computed"] += cache.computed
                    counts[kind]["reused"] += cache.reused
                    counts[kind]["rejected"] += len(cache.rejected)
        return counts

    def _add_run_counts(self, counts: dict) -> None:
        for kind, numbers in counts.items():
            for key, value in numbers.items():
                self.episodes[kind][key] += value
