"""Coverage engine: cost of adding one insertion to a 100 m x 30 m block at 5 cm.

python benchmarks/bench_coverage.py
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from vibrack.server.coverage import CoverageGrid, Insertion


def main() -> None:
    outline = np.array([[0, 0], [100, 0], [100, 30], [0, 30]], float)
    t0 = time.perf_counter()
    g = CoverageGrid(outline, cell_m=0.05)
    build = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    rack = np.array([[x, y] for y in (0.0, 0.6) for x in (0.0, 0.8, 1.6)])
    times = []
    for k in range(2000):
        centre = rng.uniform([1, 1], [97, 28])
        t0 = time.perf_counter()
        g.add(Insertion(str(k), rack + centre, 20.0, np.ones(6, bool)))
        times.append(time.perf_counter() - t0)
    g.kpis()  # first call pays SciPy's import
    t0 = time.perf_counter()
    k = g.kpis()
    kpi = time.perf_counter() - t0
    ms = 1e3 * np.array(times)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}\n")
    print("| operation | ms |")
    print("|---|---|")
    print(
        f"| build the grid ({g.shape[0]} x {g.shape[1]} = {g.inside.size / 1e6:.1f} M cells) | {1e3 * build:.1f} |"
    )
    print(
        f"| add one 6-rod insertion (mean / p99 of 2000) | {ms.mean():.3f} / {np.percentile(ms, 99):.3f} |"
    )
    print(f"| all KPIs after 2000 insertions | {1e3 * kpi:.1f} |")
    print(f"\ncovered {k['covered_pct']:.1f} %, missed {k['missed_m2']:.0f} m2")


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_coverage"):
        main()
