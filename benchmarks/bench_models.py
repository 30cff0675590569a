"""ONNX models timed in turn: the model alone, as the run-time detector opens it.

    python benchmarks/bench_models.py weights/rack_pose.onnx OLD.onnx [--rounds 3] [--runs 200] \
        [--threads 1,2] [--batch N]

Each round times every model at every thread count once (``--runs`` inferences on one
random input of the model's own shape, after 20 warm-up runs), so that a shared
machine's drift, which here is 20 % and more within minutes, falls on all of them alike;
the table gives each model's per-round wall milliseconds, their median, and the median
CPU milliseconds of a run (all of the process's threads: what the run takes from the
other stage on a 2-core machine).  A dynamic batch dimension is set as the pipeline
runs the model (``--batch`` otherwise): a refiner stage 20 patches (ten keypoints and
their mirror images), the visibility stage 10, the pose model 1.  Sessions:
``vibrack.detect.onnx_detector.open_session``, threads sleeping between runs, as the
run-time detector opens them.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np


def pipeline_batch(session) -> int:
    """The batch the pipeline runs ``session`` at (a dynamic first dimension)."""
    from vibrack.detect.visibility import is_visibility_stage
    from vibrack.rack import NUM_KEYPOINTS

    if isinstance(session.get_inputs()[0].shape[0], int):
        return session.get_inputs()[0].shape[0]
    return NUM_KEYPOINTS if is_visibility_stage(session) else 2 * NUM_KEYPOINTS


def time_model(session, runs: int, batch: int) -> tuple[float, float]:
    """(wall ms, CPU ms) of one inference of ``session`` (dynamic dims: ``batch`` first,
    1 elsewhere)."""
    inp = session.get_inputs()[0]
    shape = [d if isinstance(d, int) else 1 for d in inp.shape]
    if not isinstance(inp.shape[0], int):
        shape[0] = batch
    x = np.random.default_rng(0).random(shape, dtype=np.float32)
    for _ in range(20):
        session.run(None, {inp.name: x})
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(runs):
        session.run(None, {inp.name: x})
    return 1e3 * (time.perf_counter() - t0) / runs, 1e3 * (time.process_time() - c0) / runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", type=Path, nargs="+")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--threads", default="2", help="intra-op thread counts, comma-separated")
    ap.add_argument(
        "--batch", type=int, default=None, help="a dynamic batch (default: the pipeline's)"
    )
    a = ap.parse_args()
    from vibrack.detect.onnx_detector import DetectorError, open_session

    counts = [int(t) for t in a.threads.split(",")]
    sessions = {}
    for path in a.models:
        if not path.is_file():
            ap.error(f"{path}: no such model file")
        for n in counts:
            try:
                sessions[path, n] = open_session(path, n, spinning=False)
            except DetectorError as err:
                ap.error(str(err))
    wall: dict[tuple, list[float]] = {k: [] for k in sessions}
    cpu: dict[tuple, list[float]] = {k: [] for k in sessions}
    for _ in range(a.rounds):
        for key, session in sessions.items():
            w, c = time_model(session, a.runs, a.batch or pipeline_batch(session))
            wall[key].append(w)
            cpu[key].append(c)
    print(f"{platform.machine()}, {a.runs} runs a round\n")
    print("| model | batch | threads | wall ms, median | each round | CPU ms, median |")
    print("|---|---|---|---|---|---|")
    for (path, n), ms in wall.items():
        batch = a.batch or pipeline_batch(sessions[path, n])
        rounds = " / ".join(f"{m:.1f}" for m in ms)
        print(
            f"| {path} | {batch} | {n} | {np.median(ms):.1f} | {rounds} | "
            f"{np.median(cpu[path, n]):.1f} |"
        )


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_models"):
        main()
