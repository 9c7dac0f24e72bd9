"""Hooks other plugins and conftest files implement to extend a run (registered by ``pytest_addhooks``).

Called in active runs only (``--wm`` set); on every process for the two that add names (an xdist worker needs
the same names), on the reporting process for the two that see results.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from collections.abc import Callable

    from .degradations import Condition


@pytest.hookspec
def pytest_wmrobust_add_conditions(config: pytest.Config) -> dict[str, type[Condition]] | None:
    """Conditions to add by name: ``{name: a VisualCondition or TemporalCondition subclass}``.

    The names join the ten for ``--wm-conditions``, threshold files and reports; a built-in name cannot be taken.
    """


@pytest.hookspec
def pytest_wmrobust_add_models(config: pytest.Config) -> dict[str, Callable[..., Any]] | None:
    """Models to add by name: ``{name: factory(env=..., checkpoint=..., device=...) -> a WorldModel}``."""


@pytest.hookspec
def pytest_wmrobust_condition_result(config: pytest.Config, key: str, result: dict) -> None:
    """A condition's stage results (as ``report.json`` holds them under ``conditions[key]``), as they arrive."""


@pytest.hookspec
def pytest_wmrobust_report(config: pytest.Config, report: dict) -> dict | None:
    """Entries to add to the report: each returned dict is merged into ``report["extensions"]`` (and so into
    ``report.json`` and the Markdown report). Called each time the report is built: return, do not mutate."""
