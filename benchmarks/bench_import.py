"""What the installed plugin adds to a plain ``pytest --version``.

    python benchmarks/bench_import.py [--runs 21]

Runs ``pytest --version`` with the plugin and with ``-p no:wmrobust``,
alternating, and prints both medians and their difference; also the plugin's
own import time from ``python -X importtime``.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time


def wall(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pytest", *args], capture_output=True, check=True)
    return (time.perf_counter() - start) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=21)
    runs = parser.parse_args().runs
    with_plugin, without = [], []
    for _ in range(runs):
        with_plugin.append(wall(["--version"]))
        without.append(wall(["-p", "no:wmrobust", "--version"]))
    a, b = statistics.median(with_plugin), statistics.median(without)
    print(f"pytest --version, median of {runs}: with plugin {a:.1f} ms, without {b:.1f} ms, added {a - b:+.1f} ms")
    trace = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import pytest, pytest_wmrobust.plugin"],
        capture_output=True,
        text=True,
        check=True,
    ).stderr
    own = sum(int(m.group(1)) for m in re.finditer(r"import time:\s+(\d+) \|\s+\d+ \| +pytest_wmrobust", trace))
    print(f"import of pytest_wmrobust.plugin itself (self time of its modules): {own / 1e3:.1f} ms")


if __name__ == "__main__":
    main()
