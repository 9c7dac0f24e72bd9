"""The Hypothesis settings of ``--suite=fuzz``: a quick profile for CI and a thorough one.

Registered as the Hypothesis profile ``wmrobust`` when a run starts, so the
suite's ``@settings(settings.get_profile("wmrobust"))`` picks the one asked for
with ``--wm-fuzz-profile``; a user's other Hypothesis tests keep their own.

* quick: derandomized (the same examples every run, on every worker, so no
  example database: Hypothesis ignores one when derandomized), 6 examples,
  no deadline, and at most 15 distinct stage evaluations per test (memoised ones too), shrinking
  included: past that, new candidates are discarded and the smallest failure
  found so far is reported.
* thorough: random, 200 examples, at most 600 evaluations per test, failures
  remembered in ``<cache>/hypothesis`` and replayed first next time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class FuzzProfile:
    """Examples per test, stage evaluations per test (the bound on search and shrinking), randomness."""

    examples: int
    evaluations: int
    derandomize: bool


PROFILES = {"quick": FuzzProfile(6, 15, True), "thorough": FuzzProfile(200, 600, False)}


def register(name: str, cache: Path) -> FuzzProfile:
    """Register profile ``name`` as Hypothesis's ``wmrobust`` profile (database under ``cache``)."""
    from hypothesis import HealthCheck, settings
    from hypothesis.database import DirectoryBasedExampleDatabase

    profile = PROFILES[name]
    settings.register_profile(
        "wmrobust",
        max_examples=profile.examples,
        derandomize=profile.derandomize,
        deadline=None,
        database=None if profile.derandomize else DirectoryBasedExampleDatabase(str(cache / "hypothesis")),
        # the fixtures hold the run (model, tasks, memoised evaluations), shared by every example on purpose;
        # a discarded candidate past the evaluation budget is not a badly written strategy
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.filter_too_much],
        print_blob=False,
    )
    return profile
