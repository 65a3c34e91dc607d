"""Start-up and warm-run times of the command line, as whole processes (median of several runs).

    python benchmarks/startup.py [--runs 10]

Prints, for each command, the median / min / max wall time and the median CPU time (user + system
of the child), and the CPU model and load average it ran on: `loiter --help`, an argument error,
and a warm `loiter simulate` of the default scenario, with and without its figure (its compile
cache warmed by a first, untimed run). ``--cold`` also times the first `loiter simulate` on an
empty compile cache (a fresh ``LOITER_CACHE_DIR``; one run: it compiles for about a minute of CPU)
and prints the line it announced the compile with. The CPU times are the numbers to compare on a
busy machine. Timings are not tests: nothing here fails a build.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def _time(cmd: list[str]) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="timed runs per command (default 10)")
    ap.add_argument("--cold", action="store_true", help="also time a first simulate on an empty compile cache")
    args = ap.parse_args(argv)
    if args.runs < 1:
        print("error: --runs: must be >= 1", file=sys.stderr)
        return 2
    from loiter._cpu import cpu_model

    loiter = [sys.executable, "-m", "loiter"]
    out = Path(tempfile.mkdtemp(prefix="loiter-startup-"))
    cases = {
        "loiter --help": loiter + ["--help"],
        "loiter simulate --alpha x (argument error)": loiter + ["simulate", "--alpha", "x"],
        "loiter simulate (default scenario, warm)": loiter + ["simulate", "--force", "--out", str(out)],
        "loiter simulate --no-figure (warm)": loiter + ["simulate", "--no-figure", "--force", "--out", str(out)],
    }
    subprocess.run(cases["loiter simulate (default scenario, warm)"], check=True, capture_output=True)
    print(f"CPU: {cpu_model()}; load average before: {os.getloadavg()[0]:.2f}")
    print(f"{'command':48s} {'wall median':>12s} {'min':>8s} {'max':>8s} {'CPU median':>11s}")
    for name, cmd in cases.items():
        runs = [_time(cmd) for _ in range(args.runs)]
        walls, cpus = [w for w, _ in runs], [c for _, c in runs]
        print(f"{name:48s} {statistics.median(walls):11.3f}s {min(walls):7.3f}s {max(walls):7.3f}s "
              f"{statistics.median(cpus):10.3f}s")
    if args.cold:
        with tempfile.TemporaryDirectory(prefix="loiter-cold-cache-") as cache:
            env = {**os.environ, "LOITER_CACHE_DIR": cache, "LOITER_BACKGROUND_COMPILE": "0"}
            env.pop("NUMBA_CACHE_DIR", None)
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(loiter + ["simulate", "--force", "--out", str(out)], capture_output=True, text=True,
                                  env=env, check=True)
            wall = time.perf_counter() - t0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        said = [ln for ln in proc.stderr.splitlines() if ln.startswith("compiling")]
        print(f"{'loiter simulate (first run, empty cache)':48s} {wall:11.3f}s {'':>8s} {'':>8s} {cpu:10.3f}s")
        print(f"  it said: {said[0] if said else '(nothing)'}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
