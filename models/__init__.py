"""The shipped world models (DINO-WM, LeWM) and their weights, shipped as ``pytest_wmrobust.models``.

This folder sits at the top of the repo and is mapped into the package (pyproject's package-dir), so
it has one import name only: imported as ``models`` (from the repo root) it would be a second copy of
every module in it, with classes that are not the package's own.
"""

if __name__ != "pytest_wmrobust.models":
    raise ImportError(f"{__file__} is the package pytest_wmrobust.models; import it under that name, not {__name__!r}")
