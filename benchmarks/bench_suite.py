"""Wall time of the sensing suite on the shipped model, with and without xdist, and where it goes.

    python benchmarks/bench_suite.py [--tasks 5] [--profile cpu] [--workers 0,2]

Each configuration runs in a fresh folder (no clean-run cache), all ten
conditions and all stages. From its report.json the script splits the time
into planning (CEM, summed over every episode) and the rest (rendering,
encoding, stage measurements, start-up), per process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=5)
    parser.add_argument("--profile", default="cpu")
    parser.add_argument("--workers", default="2,0", help="xdist worker counts to time, 0 = no xdist")
    args = parser.parse_args()
    for n in (int(w) for w in args.workers.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            cmd = [
                sys.executable,
                "-m",
                "pytest",
                "-q",
                "-p",
                "no:cacheprovider",
                "--wm=dinowm",
                "--suite=sensing",
                f"--wm-tasks={args.tasks}",
                f"--wm-profile={args.profile}",
                "--wm-report=out",
                "-n",
                str(n),
            ]
            done = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
            wall = time.perf_counter() - start
            report = json.loads((Path(tmp) / "out" / "report.json").read_text())
        episodes = [t[k] for c in report["conditions"].values() for t in c["per_task"] for k in ("degraded",)]
        cleans = {t["task"]: t["clean"] for c in report["conditions"].values() for t in c["per_task"]}
        plans = sum(sum(e["plan_seconds"]) for e in [*episodes, *cleans.values()])
        procs = max(1, n)
        print(
            f"--wm-tasks {args.tasks}, profile {args.profile}, -n {n}: wall {wall / 60:.1f} min "
            f"(exit {done.returncode}); {len(episodes) + len(cleans)} episodes, "
            f"{sum(len(e['plan_seconds']) for e in [*episodes, *cleans.values()])} plans; planning "
            f"{plans / 60:.1f} process-min = {plans / (wall * procs):.0%} of {procs} process(es)' time"
        )
        print(done.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
