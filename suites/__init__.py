"""The suite files behind ``--suite=NAME``, shipped as ``pytest_wmrobust.suites``.

This folder sits at the top of the repo and is mapped into the package (pyproject's package-dir), so
it has one import name only: imported as ``suites`` (from the repo root) it would be a second copy of
every module in it, with classes that are not the package's own.
"""

if __name__ != "pytest_wmrobust.suites":
    raise ImportError(f"{__file__} is the package pytest_wmrobust.suites; import it under that name, not {__name__!r}")
