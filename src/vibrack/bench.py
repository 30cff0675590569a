"""``vibrack bench``: end-to-end frames per second of our pipeline (decode -> detect ->
solve) beside Ultralytics' own ``predict`` of the same weights in the same run, and the
solver's cost alone.  Frames: the JPEGs of a folder (decoded each time, as a camera
stream would be), processed in order; a simulated data set's ``<sequence>_<frame>`` names
start a new camera (its own fused solver and track) at each new sequence.  The fused
solver's start-up (its first 8 frames re-solve the camera, then relinearisations at 16,
32, 64, 128 frames) is front-loaded: a long single-camera sequence shows the running cost."""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import cv2
import numpy as np

from vibrack.datasets.yolo import sequence_of
from vibrack.detect.runtime import rack_detector
from vibrack.pipeline import AnglePipeline, detector_keypoints
from vibrack.sources import Frame


def bench(
    images_dir: Path,
    onnx_path: Path,
    pt_path: Path | None = None,
    n: int = 200,
    threads: int = 2,
    refiner: Path | None = None,
) -> dict:
    files = sorted(Path(images_dir).rglob("*.jpg"))[:n]
    if not files:
        raise FileNotFoundError(f"{images_dir}: no .jpg frames")
    detector = rack_detector(onnx_path, refiner, threads=threads)
    keypoints = detector_keypoints(detector)
    pipe, camera = None, None
    seen = []  # the keypoints the detector found, to time the solver alone after
    t0 = time.perf_counter()
    for i, f in enumerate(files):
        image = cv2.imread(str(f))
        name = sequence_of(f.stem)
        if name != camera:  # another camera: its own solver and track
            camera = name
            if hasattr(detector, "reset"):
                detector.reset()
            pipe = AnglePipeline(keypoints, sequence=f"bench/{name}")
        est = pipe.process(Frame(i, i / 4.0, image))
        if est.keypoints is not None:
            seen.append((est.keypoints, (image.shape[1], image.shape[0]), camera))
    ours = time.perf_counter() - t0
    from vibrack.geometry import AngleEstimator
    from vibrack.keypoints import RackObservation

    est = AngleEstimator()
    t0 = time.perf_counter()
    for i, (kp, size, cam) in enumerate(seen):
        conf = np.where(kp[:, 2] >= 0.3, 1.0, 0.0)
        est.solve(RackObservation(kp[:, :2], conf, size, sequence=cam, t=i / 4))
    solver = (time.perf_counter() - t0) / max(len(seen), 1)
    out = {
        "frames": len(files),
        "cameras": len({cam for _, _, cam in seen}),
        "ours_fps": len(files) / ours,
        "solver_ms": 1e3 * solver,
        "model_input_px": detector.size,
        "refiner": refiner is not None,
        "threads": threads,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
    }
    if pt_path is not None:
        from vibrack.detect.register import offline_ultralytics, register

        offline_ultralytics()
        register()
        import torch
        from ultralytics import YOLO

        torch.set_num_threads(threads)
        model = YOLO(str(pt_path))
        model.predict(cv2.imread(str(files[0])), imgsz=detector.size, verbose=False)
        t0 = time.perf_counter()
        for f in files:
            model.predict(cv2.imread(str(f)), imgsz=detector.size, verbose=False, device="cpu")
        out["ultralytics_predict_fps"] = len(files) / (time.perf_counter() - t0)
    return out
