"""``vibrack bench``: end-to-end frames per second of our pipeline (decode -> detect ->
solve) beside Ultralytics' own ``predict`` of the same weights in the same run (whole
passes over the same frames in turn; Ultralytics in a child process of its own), and the
solver's cost alone.  Frames: the JPEGs of a folder (decoded each time, as a camera
stream would be), processed in order; a simulated data set's ``<sequence>_<frame>`` names
start a new camera (its own sequence estimator and track) at each new sequence.  The
solver's start-up (its first frames restart the camera from each frame's own fit and keep
several hypotheses) is front-loaded: a long single-camera sequence shows the running cost.

Without a folder the bench simulates its own frames (``bench_frames``: one camera, the
seed of ``benchmarks/scenarios/bench_one_camera.yaml``), once, into a cache folder."""

from __future__ import annotations

import multiprocessing as mp
import os
import platform
import time
from pathlib import Path

import cv2
import numpy as np

from vibrack.datasets.yolo import sequence_of
from vibrack.detect.quantize import is_quantized
from vibrack.detect.refine import REFINER_THREADS
from vibrack.detect.runtime import POSE_THREADS
from vibrack.pipeline import AnglePipeline, run_pipeline
from vibrack.pipeline.detector_choice import site_keypoints
from vibrack.pipeline.sources import Frame

#: the seed of the bench's own frames (benchmarks/scenarios/bench_one_camera.yaml's)
BENCH_SEED = 5100


def bench_cache_dir() -> Path:
    """Where simulated bench frames are kept: $VIBRACK_CACHE, else $XDG_CACHE_HOME/vibrack,
    else ~/.cache/vibrack."""
    root = os.environ.get("VIBRACK_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "vibrack"
    )
    return Path(root) / "bench"


def bench_frames(n: int, seed: int = BENCH_SEED, quiet: bool = False) -> Path:
    """A folder of ``n`` simulated frames of one cab camera at 2 frames/s (seeded), made
    once and reused: the frames the bench times when it is given none.  Needs MuJoCo."""
    from vibrack.sim.dataset import simulate
    from vibrack.sim.scenario import Scenario

    out = bench_cache_dir() / f"seed{seed}_{n}"
    done = out / "complete"
    if not done.is_file():
        simulate(Scenario(seed=seed, frames=n, sequences=1, val_fraction=1.0), out, quiet=quiet)
        done.write_text(f"{n} frames, seed {seed}\n")
    return out / "images"


def _time_ours(files: list[Path], keypoints, detect_ahead: bool = True) -> tuple[float, list]:
    """One pass of our pipeline over ``files`` in order, as ``vibrack estimate`` runs it
    (``run_pipeline``: each frame detected while the one before is solved, unless not
    ``detect_ahead``; a camera's start-up frames answered again once its camera is
    known; a fresh camera, i.e. its own sequence estimator and track, at each new sequence
    name).

    Returns (seconds, [(keypoints (10, 3), (W, H), camera)] of the frames with a rack).
    """
    cameras: dict[str, list[tuple[int, Path]]] = {}
    for i, f in enumerate(files):
        cameras.setdefault(sequence_of(f.stem), []).append((i, f))
    seen = []  # the keypoints the detector found, to time the solver alone after
    final = 0  # the estimates once final (a camera's start-up frames come out late)
    sizes: dict[str, tuple[int, int]] = {}

    def decoded(camera: str, numbered: list[tuple[int, Path]]):
        for i, f in numbered:
            image = cv2.imread(str(f))
            sizes[camera] = (image.shape[1], image.shape[0])
            yield Frame(i, i / 4.0, image)

    t0 = time.perf_counter()
    for camera, numbered in cameras.items():
        keypoints.reset()  # a fresh track (and detector choice) for each camera
        pipe = AnglePipeline(keypoints, sequence=f"bench/{camera}")
        frames = decoded(camera, numbered)
        for est in run_pipeline(frames, pipe, detect_ahead=detect_ahead):
            final += 1
            if est.keypoints is not None:
                seen.append((est.keypoints, sizes[camera], camera))
    elapsed = time.perf_counter() - t0
    if final != len(files):
        raise RuntimeError(f"bench: {final} estimates for {len(files)} frames")
    return elapsed, seen


def _time_solver(seen: list) -> dict:
    """The sequence estimator alone on keypoints already found, ms a frame: the mean
    over all frames (``solver_ms``), the median once each camera is known and the median
    over its start-up frames (``SolverConfig.known_after_frames``), apart."""
    from vibrack.geometry import AngleEstimator
    from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG
    from vibrack.keypoints import RackObservation

    est = AngleEstimator()
    known, start_up, frames_of = [], [], {}
    for i, (kp, size, cam) in enumerate(seen):
        conf = np.where(kp[:, 2] >= 0.3, 1.0, 0.0)
        t0 = time.perf_counter()
        est.solve(RackObservation(kp[:, :2], conf, size, sequence=cam, t=i / 4))
        est.start_up_revisions(cam)  # a camera's first frames answered again, as in feed
        ms = 1e3 * (time.perf_counter() - t0)
        frames_of[cam] = frames_of.get(cam, 0) + 1
        (start_up if frames_of[cam] <= DEFAULT_SOLVER_CONFIG.known_after_frames else known).append(
            ms
        )
    every = known + start_up
    return {
        "solver_ms": float(np.mean(every)) if every else 0.0,
        "solver_median_ms": float(np.median(known)) if known else float("nan"),
        "solver_start_up_median_ms": float(np.median(start_up)) if start_up else float("nan"),
    }


def _ultralytics_worker(conn, pt_path: str, size: int, threads: int, files: list[str]) -> None:
    """A child process timing Ultralytics' predict of the .pt at ``size`` over ``files``
    each time it is sent ``"pass"`` (warmed up on one frame first); sends back seconds,
    or one line saying why if the model cannot be loaded."""
    try:
        from vibrack.detect.register import offline_ultralytics, register

        offline_ultralytics()
        register()
        import torch
        from ultralytics import YOLO

        torch.set_num_threads(threads)
        model = YOLO(pt_path)
        model.predict(cv2.imread(files[0]), imgsz=size, verbose=False, device="cpu")
    except Exception as err:  # noqa: BLE001 - reported to the parent as one line
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        conn.send(f"{pt_path}: Ultralytics cannot run it ({first})")
        return
    conn.send("ready")
    while conn.recv() == "pass":
        t0 = time.perf_counter()
        for f in files:
            model.predict(cv2.imread(f), imgsz=size, verbose=False, device="cpu")
        conn.send(time.perf_counter() - t0)


class _UltralyticsTimed:
    """Ultralytics' predict in its own process (so that neither side's thread pools sit
    in the other's process), one timed pass over the frames per :meth:`run`."""

    def __init__(self, pt_path: Path, size: int, threads: int, files: list[Path]):
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        args = (child, str(pt_path), size, threads, [str(f) for f in files])
        self.proc = ctx.Process(target=_ultralytics_worker, args=args, daemon=True)
        self.proc.start()
        status = self.conn.recv()
        if status != "ready":
            self.close()
            raise RuntimeError(status)

    def run(self) -> float:
        """Seconds one pass took."""
        self.conn.send("pass")
        return float(self.conn.recv())

    def close(self) -> None:
        if self.proc.is_alive():
            self.conn.send("stop")
        self.proc.join(timeout=30)


def bench(
    images_dir: Path,
    onnx_path: Path,
    pt_path: Path | None = None,
    n: int = 200,
    threads: int = POSE_THREADS,
    refiner: Path | None = None,
    passes: int = 1,
    detect_ahead: bool = True,
    looks: Path | None = None,
) -> dict:
    """Frames/s of our pipeline and of Ultralytics' predict over the first ``n`` frames,
    ``passes`` times, taking turns (ours, theirs, ours, ...: a shared machine's load,
    which drifts by 20 % and more from one run to the next here, then falls on both
    alike).  Ultralytics runs in a child process of its own, idle while ours runs.

    Returns ``ours_fps`` / ``ultralytics_predict_fps`` (the medians over the passes), the
    per-pass lists ``*_passes``, ``ours_ahead_passes`` (passes where ours was at least
    as fast as Ultralytics'), the solver alone (``solver_ms``: the mean a frame;
    ``solver_median_ms`` once a camera is known, ``solver_start_up_median_ms`` over its
    start-up frames) and the set-up (``threads``: our pose
    model's ONNX Runtime threads; Ultralytics runs torch on every core, its default).
    ``detect_ahead``: ours
    detects each frame while it solves the one before (``vibrack.pipeline.prefetch``), as
    ``vibrack estimate`` does; False: frame by frame.
    """
    files = sorted(Path(images_dir).rglob("*.jpg"))[:n]
    if not files:
        raise FileNotFoundError(f"{images_dir}: no .jpg frames")
    if passes < 1:
        raise ValueError(f"passes={passes}: give at least one pass")
    keypoints = site_keypoints(onnx_path, refiner, looks, threads=threads)
    size = getattr(keypoints, "first", keypoints).detector.size  # the pose model's input side
    theirs_timed = None
    # Ultralytics as it runs by default: torch's threads on every core
    theirs_threads = os.cpu_count() or 1
    if pt_path is not None:
        theirs_timed = _UltralyticsTimed(pt_path, size, theirs_threads, files)
    ours, theirs, seen = [], [], []
    try:
        for _ in range(passes):
            # a fresh camera each pass
            seconds, seen = _time_ours(files, keypoints, detect_ahead)
            ours.append(len(files) / seconds)
            if theirs_timed is not None:
                theirs.append(len(files) / theirs_timed.run())
    finally:
        if theirs_timed is not None:
            theirs_timed.close()
    out = {
        "frames": len(files),
        "cameras": len({cam for _, _, cam in seen}),
        "passes": passes,
        "ours_fps": float(np.median(ours)),
        "ours_fps_passes": ours,
        **_time_solver(seen),
        "model_input_px": size,
        "pose_model": Path(onnx_path).name,
        "pose_model_8bit": is_quantized(onnx_path),
        "refiner": refiner is not None,
        "looks_detector": looks is not None,
        "threads": threads,
        "refiner_threads": REFINER_THREADS,
        "detect_ahead": detect_ahead,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
    }
    if theirs:
        out["ultralytics_predict_fps"] = float(np.median(theirs))
        out["ultralytics_threads"] = theirs_threads
        out["ultralytics_predict_fps_passes"] = theirs
        out["ours_ahead_passes"] = int(sum(a >= b for a, b in zip(ours, theirs, strict=True)))
    return out
