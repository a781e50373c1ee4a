"""Command latency: wall time of short CLI invocations (what a Makefile of many calls pays).

Plain script (timings live in bench/, never in tests)::

    .venv/bin/python bench/bench_cli.py [--repeat 5]

Each command runs as a fresh process (``python -m bipedcli``) against a temporary user
library beside the shipped one; the cached ``simulate`` is run once first so that the timed
calls read the stored run back. Prints the best and the median wall time per command.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = [
    ("--version",),
    ("--help",),
    ("library", "ls", "--kind", "gait"),
    ("library", "show", "ch6-ba"),
    ("report", "table", "--chapter", "6"),
    ("simulate", "ch6-ba"),  # cached after the warm-up run
]


def _run(lib: Path, args: tuple[str, ...]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "bipedcli", "--library", str(lib), "--quiet", *args],
                   check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    """Time the commands and print one line each."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    lib = Path(tempfile.mkdtemp(prefix="bench_cli_")) / "lib"
    _run(lib, ("simulate", "ch6-ba"))  # store the run (and compile what it needs)
    print(f"best / median of {args.repeat} wall times, fresh process each")
    for cmd in COMMANDS:
        times = [_run(lib, cmd) for _ in range(args.repeat)]
        best, median = min(times), statistics.median(times)
        print(f"bipedcli {' '.join(cmd):32s} {best:6.2f} s / {median:.2f} s", flush=True)


if __name__ == "__main__":
    main()
