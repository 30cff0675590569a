"""ONNX models timed in turn: the model alone, as the run-time detector opens it.

    python benchmarks/bench_models.py weights/rack_pose.onnx OLD.onnx [--rounds 3] [--runs 200]

Each round times every model once (``--runs`` inferences on one random input of the
model's own shape, after 20 warm-up runs), so that a shared machine's drift, which here is
20 % and more within minutes, falls on all of them alike; the table gives each model's
per-round milliseconds and their median.  Sessions: ``vibrack.detect.onnx_detector.
open_session`` (2 intra-op threads unless ``--threads``), the detector's own options.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np


def time_model(session, runs: int) -> float:
    """Mean milliseconds of one inference of ``session`` (dynamic dims set to 1)."""
    inp = session.get_inputs()[0]
    shape = [d if isinstance(d, int) else 1 for d in inp.shape]
    x = np.random.default_rng(0).random(shape, dtype=np.float32)
    for _ in range(20):
        session.run(None, {inp.name: x})
    t0 = time.perf_counter()
    for _ in range(runs):
        session.run(None, {inp.name: x})
    return 1e3 * (time.perf_counter() - t0) / runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", type=Path, nargs="+")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    from vibrack.detect.onnx_detector import DetectorError, open_session

    sessions = {}
    for path in a.models:
        if not path.is_file():
            ap.error(f"{path}: no such model file")
        try:
            sessions[path] = open_session(path, a.threads)
        except DetectorError as err:
            ap.error(str(err))
    times: dict[Path, list[float]] = {p: [] for p in a.models}
    for _ in range(a.rounds):
        for path, session in sessions.items():
            times[path].append(time_model(session, a.runs))
    print(
        f"| model | ms per inference, median | each round |  ({platform.machine()}, {a.threads} threads)"
    )
    print("|---|---|---|")
    for path, ms in times.items():
        rounds = " / ".join(f"{m:.1f}" for m in ms)
        print(f"| {path} | {np.median(ms):.1f} | {rounds} |")


if __name__ == "__main__":
    main()
