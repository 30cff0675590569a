"""Cache the detector's keypoints on an evaluation's frames, then replay solver changes.

``vibrack evaluate`` renders and detects every frame (about 45 s a seed here); a change
to the geometry only needs the keypoints again.  This caches them once per seed and
replays the robust solver over the cache in a few seconds, scoring exactly as
``vibrack evaluate`` does (same runs, same confidence threshold, Table 1 / Table 2)::

    python benchmarks/cached_detections.py cache --seed 2024 --out det_2024.npz [--weights X.onnx] [--no-mirror]
    python benchmarks/cached_detections.py replay det_2024.npz [--no-placement] [--worst 6]

The cache holds, per frame: run, t (s), phase, insertion, true angle (deg), detected
keypoints (10, 3; NaN when no rack), the true 2-D keypoints with visibility (10, 3) and
3-D keypoints in the camera frame (10, 3, metres), and the image size (W, H).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np


def cache(
    seed: int,
    out: Path,
    runs: int,
    seconds: float,
    scenario: Path | None,
    weights: Path | None = None,
    mirror: bool = True,
) -> None:
    """Run ``vibrack evaluate``'s loop (``evaluate_runs``) and keep every frame's keypoints."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS, rack_detector
    from vibrack.evaluate.run import evaluate_runs
    from vibrack.pipeline import detector_keypoints
    from vibrack.sim.scenario import load_scenario

    sc = load_scenario(scenario, seed=seed)
    sc = sc.model_copy(update={"frames": int(seconds * sc.fps)})
    detect = detector_keypoints(
        rack_detector(Path(weights or DEFAULT_WEIGHTS), DEFAULT_REFINER, mirror=mirror)
    )
    rec: dict[str, list] = {
        k: [] for k in ["run", "t", "phase", "insertion", "truth", "kp", "kp2d", "kp3d", "size"]
    }

    def keep(frame, kp, _box, score) -> None:
        labels = frame.meta["sim"].labels
        for key, value in (
            ("run", score.run), ("t", score.t_s), ("phase", score.phase),
            ("insertion", score.insertion), ("truth", score.truth_deg),
            ("kp", np.full((10, 3), np.nan) if kp is None else kp),
            ("kp2d", labels.keypoints_2d), ("kp3d", labels.keypoints_3d_cam),
            ("size", frame.image.shape[1::-1]),
        ):  # fmt: skip
            rec[key].append(value)

    evaluate_runs(sc, runs, detect, on_frame=keep)
    np.savez(out, seed=seed, **{k: np.array(v) for k, v in rec.items()})
    print(f"wrote {out} ({len(rec['run'])} frames)")


def replay(path: Path, placement: bool, worst: int, scenario: Path | None) -> dict:
    """Run the robust solver over a cache; print and return Table 1's sum row and the hold."""
    from vibrack.evaluate.run import FrameScore, RunResult, abs_err_deg, table1, table2
    from vibrack.geometry import AngleEstimator
    from vibrack.keypoints import RackObservation
    from vibrack.pipeline import keypoint_weights
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario
    from vibrack.track import OneEuroAngleFilter

    z = np.load(path)
    placed = installed_camera_placement(load_scenario(scenario, seed=int(z["seed"])))
    result, current = RunResult(), None
    for i in range(len(z["run"])):
        run = int(z["run"][i])
        if run != current:  # a new episode is a new camera
            current = run
            est = AngleEstimator("robust", placement=placed if placement else None)
            smooth = OneEuroAngleFilter()
        kp, (W, H), t = z["kp"][i], z["size"][i], float(z["t"][i])
        angle, reason = None, "no_rack"
        if not np.isnan(kp).all():
            conf = keypoint_weights(kp)
            obs = RackObservation(kp[:, :2], conf, (int(W), int(H)), sequence=f"run{run}", t=t)
            r = est.solve(obs)
            angle, reason = (r.angle_deg, None) if r.ok else (None, r.reason)
        result.frames.append(
            FrameScore(
                run,
                t,
                str(z["phase"][i]),
                int(z["insertion"][i]),
                float(z["truth"][i]),
                angle,
                None,
                smooth.update(t, angle),
                None,
                reason,
            )
        )
    total = table1(result, int(z["run"].max()) + 1)[-1]["robust"]
    hold = table2(result)

    def deg(v, fmt: str = ".2f") -> str:  # None: no answered frame / no hold in the runs
        return "-" if v is None else format(v, fmt)

    print(
        f"{path}: mean {deg(total['mean'], '.3f')} deg, max {deg(total['max'])} deg, failures "
        f"{100 * total['failure_rate']:.2f} %, hold {deg(hold['hold_precision_deg'])} / "
        f"{deg(hold['hold_precision_filtered_deg'])} deg (frames / filtered)"
    )
    scored = [
        (abs_err_deg(f.robust_deg, f.truth_deg), f)
        for f in result.frames
        if f.robust_deg is not None
    ]
    for err, f in sorted(scored, key=lambda e: -e[0])[:worst]:
        print(
            f"  {err:6.2f} deg  run {f.run} t {f.t_s:5.1f} s  truth {f.truth_deg:6.1f}  {f.phase}"
        )
    for f in result.frames:
        if f.reason:
            print(
                f"  failed     run {f.run} t {f.t_s:5.1f} s  truth {f.truth_deg:6.1f}  {f.reason}"
            )
    return {"table1": total, "hold": hold, "result": result}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("cache", help="render, detect and save the keypoints of a seed's runs")
    c.add_argument("--seed", type=int, default=2024)
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--runs", type=int, default=3)
    c.add_argument("--seconds", type=float, default=60.0)
    c.add_argument("--scenario", type=Path, default=None)
    c.add_argument("--weights", type=Path, default=None, help="a pose ONNX (default: shipped)")
    c.add_argument("--no-mirror", action="store_true", help="the refiner without mirror averaging")
    r = sub.add_parser("replay", help="the robust solver over a cache, scored as vibrack evaluate")
    r.add_argument("cache", type=Path)
    r.add_argument("--no-placement", action="store_true", help="the ablation")
    r.add_argument("--worst", type=int, default=6, help="list this many worst frames")
    r.add_argument("--scenario", type=Path, default=None, help="the scenario the cache came from")
    a = ap.parse_args()
    if a.cmd == "cache":
        cache(a.seed, a.out, a.runs, a.seconds, a.scenario, a.weights, not a.no_mirror)
    else:
        if not a.cache.is_file():
            ap.error(f"{a.cache}: no such cache (make one with the cache command)")
        replay(a.cache, not a.no_placement, a.worst, a.scenario)


if __name__ == "__main__":
    main()
