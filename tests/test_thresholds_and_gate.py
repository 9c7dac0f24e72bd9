"""Threshold files and release-gate rules, as units (the suite tests run them end to end)."""

import pytest

from pytest_wmrobust import checks, gate, thresholds


def test_most_specific_threshold_wins(tmp_path):
    (tmp_path / "pyproject.toml").write_text(
        "[tool.wmrobust]\nresidual_max = 0.4\n[tool.wmrobust.conditions.delay_10]\nresidual_max = 0.9\n"
        "[tool.wmrobust.models.lewm]\nresidual_max = 0.6\n[tool.wmrobust.models.lewm.conditions.delay_10]\n"
        "residual_max = 1.2\n"
    )
    t = thresholds.load(tmp_path)
    assert t.get("residual_max", "low_light", "dinowm") == 0.4
    assert t.get("residual_max", "delay_10", "dinowm") == 0.9
    assert t.get("residual_max", "low_light", "lewm") == 0.6
    assert t.get("residual_max", "delay_10", "lewm") == 1.2
    assert t.get("same_top_min", "delay_10", "lewm") == thresholds.DEFAULTS["same_top_min"]


def test_wmrobust_toml_is_read_first_and_no_file_means_defaults(tmp_path):
    assert thresholds.load(tmp_path).source == "shipped defaults"
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    assert thresholds.load(tmp_path).source == "shipped defaults"
    (tmp_path / "wmrobust.toml").write_text("same_top_min = 0.2\n")
    assert thresholds.load(tmp_path).get("same_top_min", "delay_5", "dinowm") == 0.2


@pytest.mark.parametrize(
    "text, message",
    [
        ("residual_max = = 1\n", r"not valid TOML: .*line 1"),
        ("residual_max = 'high'\n", r"residual_max = 'high' must be a number"),
        ("[conditions.fog]\nresidual_max = 1\n", r"unknown condition conditions.fog; allowed: low_light"),
        ("[conditions.delay_5]\nmodels = 1\n", r"unknown key conditions.delay_5.'models'"),
    ],
)
def test_malformed_files_name_the_problem(tmp_path, text, message):
    (tmp_path / "wmrobust.toml").write_text(text)
    with pytest.raises(thresholds.ThresholdError, match=message):
        thresholds.load(tmp_path)


def test_gate_rules_parse_and_judge():
    rules = gate.parse_rules("residual=0.05, sr_degraded=10%")
    assert [str(r) for r in rules] == ["residual=0.05", "sr_degraded=10%"]
    base = {"conditions": {"delay_5": {"stages": {"internal": {"residual": 0.30}, "outcome": {"sr_degraded": 0.60}}}}}
    cur = {
        "conditions": {
            "delay_5": {"stages": {"internal": {"residual": 0.36}, "outcome": {"sr_degraded": 0.55}}},
            "low_light": {"stages": {"internal": {"residual": 9.0}, "outcome": {"sr_degraded": 0.0}}},
        }
    }
    rows = gate.compare(cur, base, rules)
    assert [(r.condition, r.rule.metric, r.regressed) for r in rows] == [
        ("delay_5", "residual", True),
        ("delay_5", "sr_degraded", False),
    ]
    assert "1 regression(s) in 2 comparisons" in gate.table(rows, "base.json")


@pytest.mark.parametrize(
    "text, message",
    [
        ("residual", "bad rule 'residual'"),
        ("speed=1", "bad rule 'speed=1'"),
        ("residual=x", "limit 'x' of residual is not a number"),
        ("residual=-1", "must be >= 0"),
        ("", "no rules given"),
    ],
)
def test_bad_rules_are_clear(text, message):
    with pytest.raises(gate.GateError, match=message):
        gate.parse_rules(text)


def _report(conditions, models=("dinowm",)):
    stages = {
        "internal": {"d_repr": 1.0, "residual": 0.3, "median_rank": 1.0, "same_top_fraction": 0.5},
        "outcome": {"sr_degraded": 0.6, "dsr": 0.0},
    }
    return {
        "models": {m: {} for m in models},
        "conditions": {c: {"stages": {k: dict(v) for k, v in stages.items()}} for c in conditions},
    }


def test_a_gate_with_nothing_in_common_is_an_error_not_a_pass():
    rules = gate.parse_rules("residual=0.1")
    with pytest.raises(
        gate.GateError,
        match=r"nothing to compare .*condition\(s\) only in the baseline: delay_5; "
        r"condition\(s\) only in this run: low_light",
    ):
        gate.compare(_report(["low_light"]), _report(["delay_5"]), rules)
    with pytest.raises(gate.GateError, match="nothing to compare"):
        gate.compare(_report([]), _report([]), rules)


def test_one_sided_conditions_and_models_are_listed():
    notes = gate.one_sided(_report(["low_light", "delay_5"], ("dinowm", "lewm")), _report(["low_light"]))
    assert notes == ["model(s) only in this run: lewm", "condition(s) only in this run: delay_5"]


@pytest.mark.parametrize("base, cur", [(float("nan"), 0.3), (0.3, float("nan")), (None, 0.3)])
def test_nan_or_missing_on_either_side_is_a_regression(base, cur):
    b, c = _report(["delay_5"]), _report(["delay_5"])
    b["conditions"]["delay_5"]["stages"]["internal"]["residual"] = base
    c["conditions"]["delay_5"]["stages"]["internal"]["residual"] = cur
    (row,) = gate.compare(c, b, gate.parse_rules("residual=10"))
    assert row.regressed


@pytest.mark.parametrize(
    "content, message",
    [
        (b"[1, 2]", "a report is a JSON object, this file holds a list"),
        (b'"text"', "holds a str"),
        (b"\xff\xfe\x00binary", "cannot read a report \\(UnicodeDecodeError"),
        (
            b'{"schema": "pytest-wmrobust/report", "version": 1, "taskset": 5, "conditions": {}}',
            "'taskset' must be an object",
        ),
        (
            b'{"schema": "pytest-wmrobust/report", "version": 1, "taskset": {}, "conditions": {"a": {"stages": '
            b'{"internal": {"d_repr": null}}}}}',
            "conditions.a.stages.internal.d_repr \\(d_repr\\) must be a number, found None",
        ),
    ],
)
def test_malformed_baselines_are_refused_before_the_run(tmp_path, content, message):
    path = tmp_path / "base.json"
    path.write_bytes(content)
    with pytest.raises(gate.GateError, match=message):
        gate.load_baseline(path)


@pytest.mark.parametrize("text", ["residual=nan", "residual=inf", "residual=-inf%"])
def test_non_finite_limits_are_refused(text):
    with pytest.raises(gate.GateError, match="must be a finite number"):
        gate.parse_rules(text)


def test_nan_fails_every_stage_check():

    nan = float("nan")
    judged = checks.internal({"d_repr": nan, "residual": nan, "same_top_fraction": nan}, lambda key: 0.5)
    assert not any(c.passed for c in judged.values())
    assert not checks.outcome(nan, -0.25, 50).passed and not checks.recovery(nan, 0.5).passed
    assert checks.prediction(0.2, 0.5).passed and not checks.prediction(0.5, 0.5).passed
    assert checks.planning(0.5, 0.5).passed and checks.planning(0.5, 0.5).rule == "same_top_fraction >= 0.5"


def test_a_stage4_check_that_no_outcome_could_pass_is_undecidable_and_says_how_many_tasks_decide_it():
    from pytest_wmrobust.stats import tango_ci

    few = checks.outcome(tango_ci(0, 0, 5)[0], -0.25, 5)  # no flips at all: the lower end is still about -0.43
    assert few.outcome == "undecidable" and not few.passed
    need = checks.tasks_to_decide(-0.25)
    assert tango_ci(0, 0, need)[0] > -0.25 >= tango_ci(0, 0, need - 1)[0]  # the fewest tasks that can pass
    assert f"at least {need} tasks decide it" in few.undecidable and "with 5 tasks" in few.undecidable
    enough = checks.outcome(tango_ci(0, 0, 50)[0], -0.25, 50)
    assert enough.outcome == "passed" and not enough.undecidable
    assert checks.outcome(-0.5, -0.25, 50).outcome == "failed"  # decidable, and failed
    never = checks.outcome(tango_ci(0, 0, 50)[0], 0.0, 50)  # with no flips the lower end is below 0 for every n
    assert never.outcome == "undecidable" and "no task count decides it" in never.undecidable
