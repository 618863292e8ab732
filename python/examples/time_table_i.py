"""How long a 6 s Table I run takes from Python (the main job,
sim-conv-ff-step: 24 000 control periods at 4 kHz), against the same run by
the plant-sim CLI, and four such runs on four threads against one after the
other (the GIL is released while the engine runs).

    python examples/time_table_i.py [--repeat N]

Prints the best of N wall times of each.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import gfm_va

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "params" / "scenarios" / "sim-conv-ff-step.toml"
CLI = REPO / "target" / "release" / "plant-sim"


def best(f, n):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    n = ap.parse_args().repeat

    r = gfm_va.run(SCENARIO)
    rows = len(r.columns["t_s"])
    py = best(lambda: gfm_va.run(SCENARIO), n)
    print(f"gfm_va.run, 6 s Table I ({rows} periods, every column kept): {py:.3f} s")
    print(f"  of which the engine (summary wall_s): {r.summary['wall_s']:.3f} s")
    if CLI.exists():
        with tempfile.TemporaryDirectory() as d:
            cli = best(lambda: subprocess.run([str(CLI), "run", str(SCENARIO), "--json", "--out", d],
                                              check=True, capture_output=True), n)
        print(f"plant-sim run --json (process, CSV written): {cli:.3f} s")
    seq = best(lambda: [gfm_va.run(SCENARIO) for _ in range(4)], max(1, n // 2))
    with ThreadPoolExecutor(4) as pool:
        par = best(lambda: list(pool.map(lambda _: gfm_va.run(SCENARIO), range(4))), max(1, n // 2))
    print(f"4 runs in sequence: {seq:.3f} s; on 4 threads: {par:.3f} s ({seq / par:.2f}x)")


if __name__ == "__main__":
    main()
