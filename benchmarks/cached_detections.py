"""Cache the detector's keypoints on an evaluation's frames, then replay solver changes.

``vibrack evaluate`` renders and detects every frame (about 45 s a seed here); a change
to the geometry only needs the keypoints again.  This caches them once per seed and
replays the robust solver over the cache in a few seconds, scoring exactly as
``vibrack evaluate`` does (same runs, same confidence threshold, Table 1 / Table 2)::

    python benchmarks/cached_detections.py cache --seed 2024 --out det_2024.npz [--weights X.onnx] [--refiner A.onnx,B.onnx] [--no-mirror]
    python benchmarks/cached_detections.py replay det_2024.npz [--no-placement] [--no-second-look] [--worst 6] [--live-start-up] [--holds] [--set FIELD=VALUE]
    python benchmarks/cached_detections.py solver-time det_2024.npz [--rounds 2]

The replay lists the worst frames, the frames answered from the second look and every
refused frame (with what its first look would have answered, fitted anyway at the
camera as it stood, and how far its keypoints were from the true ones); ``--holds`` also
every vibration cycle's hold, of every run (Table 2 scores only run 1's first).
``solver-time`` times the robust solver alone on the cache's first looks (CPU time per
frame, each run a fresh camera, start-up revisions included, as ``vibrack bench``'s
solver column); run it with ``PYTHONPATH=OLD/src`` for another version of the solver.

The cache holds, per frame: run, t (s), phase, insertion, true angle (deg), detected
keypoints (10, 3; NaN when no rack), the detector's further looks at the same frame
(5, 10, 3: mirrored, then the other crops plain and mirrored, ``DetectorKeypoints.
looks_again``; NaN where a look found no rack), the true 2-D keypoints with visibility (10, 3) and
3-D keypoints in the camera frame (10, 3, metres), and the image size (W, H).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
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
    refiner: tuple[Path, ...] | None = None,
) -> None:
    """Run ``vibrack evaluate``'s loop (``evaluate_runs``) and keep every frame's keypoints
    (``refiner``: the stage files in order, default the shipped ones)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS, rack_detector
    from vibrack.evaluate.run import evaluate_runs
    from vibrack.pipeline import RECROP_SCALES, detector_keypoints
    from vibrack.sim.scenario import load_scenario

    sc = load_scenario(scenario, seed=seed)
    sc = sc.model_copy(update={"frames": int(seconds * sc.fps)})
    detector = detector_keypoints(
        rack_detector(
            Path(weights or DEFAULT_WEIGHTS),
            DEFAULT_REFINER if refiner is None else refiner,
            mirror=mirror,
        )
    )
    first: dict = {}  # frame index -> (first look, further looks), until the frame is scored

    class Recorded:
        """The detector, keeping each frame's first look (the loop may show another) and
        all its further looks, taken at once: the crops they use are this frame's."""

        def __call__(self, frame):
            out = detector(frame)
            looks = list(detector.looks_again(frame)) if out[0] is not None else []
            first[frame.index] = (out[0], looks)
            return out

        def looks_again(self, frame):
            return iter(first[frame.index][1])

    rec: dict[str, list] = {
        k: []
        for k in [
            "run",
            "t",
            "phase",
            "insertion",
            "truth",
            "kp",
            "kp_looks",
            "kp2d",
            "kp3d",
            "size",
        ]
    }

    def keep(frame, _kp, _box, score) -> None:
        labels = frame.meta["sim"].labels
        kp, looks = first.pop(frame.index)
        nan = np.full((10, 3), np.nan)
        looks = [nan if look is None else look[0] for look in looks]
        looks += [nan] * (1 + 2 * len(RECROP_SCALES) - len(looks))
        for key, value in (
            ("run", score.run), ("t", score.t_s), ("phase", score.phase),
            ("insertion", score.insertion), ("truth", score.truth_deg),
            ("kp", nan if kp is None else kp),
            ("kp_looks", np.array(looks)),
            ("kp2d", labels.keypoints_2d), ("kp3d", labels.keypoints_3d_cam),
            ("size", frame.image.shape[1::-1]),
        ):  # fmt: skip
            rec[key].append(value)

    evaluate_runs(sc, runs, Recorded(), on_frame=keep)
    np.savez(out, seed=seed, **{k: np.array(v) for k, v in rec.items()})
    print(f"wrote {out} ({len(rec['run'])} frames)")


def replay(
    path: Path,
    placement: bool,
    worst: int,
    scenario: Path | None,
    second_look: bool = True,
    start_up: bool = True,
    max_looks: int | None = None,
    holds: bool = False,
    config=None,
) -> dict:
    """Run the robust solver over a cache; print and return Table 1's sum row and the hold
    (``max_looks``: try only the first that many further looks of a refused frame; None all;
    ``config``: a ``SolverConfig``, None the default)."""
    from vibrack.evaluate.run import NO_RACK, FrameScore, RunResult, abs_err_deg, table1, table2
    from vibrack.geometry import AngleEstimator
    from vibrack.pipeline import (
        MAX_START_UP_HOLD_S,
        RECROP_SCALES,
        StartUpHold,
        solve_with_second_look,
    )
    from vibrack.pipeline.sources import Frame
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario
    from vibrack.track import OneEuroAngleFilter

    # the cache's further looks, in the order DetectorKeypoints.looks_again takes them
    look_names = ["mirrored"] + [
        f"crop {scale:g}" + (" mirrored" if mirrored else "")
        for scale in RECROP_SCALES
        for mirrored in (False, True)
    ]

    class Cached:
        """A cached frame's further looks (K, 10, 3), as ``DetectorKeypoints.looks_again``
        gives them (NaN: no rack in that look)."""

        def __init__(self, looks):
            self.looks = looks

        def looks_again(self, _frame):
            for k, kp in enumerate(self.looks):
                yield None if np.isnan(kp).all() else (kp, None, 1, look_names[k])

    z = np.load(path)
    placed = installed_camera_placement(load_scenario(scenario, seed=int(z["seed"])))
    result, current, held = RunResult(), None, None
    explained: dict[tuple[int, float], str] = {}  # refused frames: what a fit would say
    answered_by: dict[tuple[int, float], str] = {}  # frames answered from a further look

    def score(i: int, r) -> None:
        """Table 1's record of cached frame ``i`` answered ``r``, as ``evaluate_runs``."""
        result.frames.append(
            FrameScore(
                int(z["run"][i]),
                float(z["t"][i]),
                str(z["phase"][i]),
                int(z["insertion"][i]),
                float(z["truth"][i]),
                r.angle_deg if r.ok else None,
                None,
                smooth.update(float(z["t"][i]), r.angle_deg if r.ok else None),
                None,
                r.reason,
                r.extra.get("second_look"),
                int((z["kp2d"][i][:, 2] < 2).sum()),
                r.extra.get("first_answer_deg"),
            )
        )

    for i in range(len(z["run"])):
        run = int(z["run"][i])
        if run != current:  # a new episode is a new camera
            for j, r in held.flush() if held else ():
                score(j, r)
            current = run
            est = AngleEstimator("robust", placement=placed if placement else None, config=config)
            held = StartUpHold(est, f"run{run}", MAX_START_UP_HOLD_S if start_up else None)
            smooth = OneEuroAngleFilter()
        kp, (W, H), t = z["kp"][i], z["size"][i], float(z["t"][i])
        r = NO_RACK
        if not np.isnan(kp).all():
            # the frame as the pipeline sees it: an image of the right size, and the
            # cached further looks as its second looks (none with --no-second-look)
            frame = Frame(i, t, np.zeros((int(H), int(W), 1), np.uint8))
            if not second_look:
                looks = Cached([])
            elif "kp_looks" in z:
                looks = Cached(z["kp_looks"][i][:max_looks])
            else:  # a cache made before the further crops: the mirrored look alone
                looks = Cached(z["kp_mirror"][i][None])
            r, looked = solve_with_second_look(est, kp, frame, looks, f"run{run}")
            if looked is not None:
                answered_by[(run, t)] = looked[3]
            if not r.ok:
                explained[(run, t)] = _refused_fit(
                    est, kp, z["kp2d"][i], (W, H), float(z["truth"][i]), t
                )
        for j, final in held.push(i, r, t):
            score(j, final)
    for j, r in held.flush():
        score(j, r)
    second_looks = sum(f.second_look == "answered" for f in result.frames)
    total = table1(result, int(z["run"].max()) + 1)[-1]["robust"]
    hold = table2(result)

    def deg(v, fmt: str = ".2f") -> str:  # None: no answered frame / no hold in the runs
        return "-" if v is None else format(v, fmt)

    print(
        f"{path}: mean {deg(total['mean'], '.3f')} deg, max {deg(total['max'])} deg, failures "
        f"{100 * total['failure_rate']:.2f} % ({100 * total['failure_rate_in_sight']:.2f} % with "
        f"the rack in sight), hold {deg(hold['hold_precision_deg'])} / "
        f"{deg(hold['hold_precision_filtered_deg'])} deg (frames / filtered), "
        f"{second_looks} answered from a second look"
    )
    scored = [
        (abs_err_deg(f.robust_deg, f.truth_deg), f)
        for f in result.frames
        if f.robust_deg is not None
    ]
    for err, f in sorted(scored, key=lambda e: -e[0])[:worst]:
        print(
            f"  {err:6.2f} deg  run {f.run} t {f.t_s:5.1f} s  truth {f.truth_deg:6.1f}  {f.phase}"
            f"  ({f.hidden_keypoints} of 10 keypoints out of sight)"
        )
    for err, f in scored:
        if f.second_look == "answered":
            print(
                f"  {err:6.2f} deg  run {f.run} t {f.t_s:5.1f} s  truth {f.truth_deg:6.1f}  "
                f"answered from a second look ({answered_by.get((f.run, f.t_s), '?')})"
            )
    for f in result.frames:
        if f.reason:
            print(
                f"  failed     run {f.run} t {f.t_s:5.1f} s  truth {f.truth_deg:6.1f}  {f.reason}"
                f"  ({f.hidden_keypoints} of 10 keypoints out of sight)"
                + explained.get((f.run, f.t_s), "")
            )
    if holds:
        print_every_hold(result)
    return {"table1": total, "hold": hold, "result": result, "second_looks": second_looks}


def print_every_hold(result) -> None:
    """Each vibration cycle of each run: when it starts, the true angle, the largest
    per-second deviation (Table 2's hold, for every cycle), the signed mean deviation
    (a bias of the whole hold), refused frames and the mean number of hidden keypoints."""
    from vibrack.evaluate.run import hold_deviations_deg

    for run in sorted({f.run for f in result.frames}):
        starts: dict[int, float] = {}  # insertion -> its first frame's time, in time order
        for f in result.frames:
            if f.run == run and f.phase == "vibrate":
                starts.setdefault(f.insertion, f.t_s)
        for ins in sorted(starts, key=starts.get):
            hold = [
                f for f in result.frames if (f.run, f.insertion, f.phase) == (run, ins, "vibrate")
            ]
            dev = hold_deviations_deg(hold, [f.robust_deg for f in hold])
            refused = sum(f.robust_deg is None for f in hold)
            hidden = np.mean([f.hidden_keypoints for f in hold])
            worst = f"{max(abs(d) for d in dev):.2f}" if dev else "-"
            mean = f"{np.mean(dev):+.2f}" if dev else "-"
            print(
                f"  hold: run {run + 1} insertion {ins} from {hold[0].t_s:5.1f} s, truth "
                f"{np.mean([f.truth_deg for f in hold]):6.1f} deg: worst second {worst} deg, "
                f"mean {mean} deg, {refused} refused, {hidden:.1f} of 10 keypoints hidden"
            )


def solver_time(path: Path, rounds: int) -> list[float]:
    """CPU milliseconds per frame of the robust solver over the cache's first looks, once
    per round (printed and returned).  The loop of ``vibrack.apps.bench``'s solver column, kept
    here rather than imported so that it runs against an older ``src`` too (the version
    compared), and on CPU time rather than wall time (this machine's speed drifts)."""
    from vibrack.geometry import AngleEstimator
    from vibrack.keypoints import RackObservation
    from vibrack.pipeline import MIN_KEYPOINT_CONF

    z = np.load(path)
    kp_all, runs, sizes = z["kp"], z["run"], z["size"]
    out = []
    for _ in range(rounds + 1):  # the first round warms up
        est, frames = AngleEstimator(), 0
        t0 = time.process_time()
        for i in range(len(runs)):
            kp = kp_all[i]
            if np.isnan(kp).all():
                continue
            conf = np.where(kp[:, 2] >= MIN_KEYPOINT_CONF, 1.0, 0.0)
            size = (int(sizes[i][0]), int(sizes[i][1]))
            est.solve(RackObservation(kp[:, :2], conf, size, sequence=f"run{runs[i]}", t=i / 2))
            est.start_up_revisions(f"run{runs[i]}")
            frames += 1
        out.append(1e3 * (time.process_time() - t0) / max(frames, 1))
    out = out[1:]
    print(f"{path}: solver {' / '.join(f'{ms:.2f}' for ms in out)} ms a frame (CPU time)")
    return out


def _refused_fit(est, kp, true_kp, size, truth_deg: float, t_s: float) -> str:
    """For a refused frame: the error (deg) of its first look fitted at the camera as it
    stood, the fit's RMS, and how far its detected keypoints were from the true ones."""
    from vibrack.angles import rack_angle_error_deg
    from vibrack.errors import VibrackError
    from vibrack.keypoints import RackObservation
    from vibrack.pipeline import keypoint_weights

    solver = next(iter(est._sequences.values()), None)  # one camera per run
    if solver is None or solver.state is None:
        return ""
    W, H = (int(v) for v in size)
    obs = RackObservation(kp[:, :2], keypoint_weights(kp), (W, H))
    try:
        theta, rms = solver.fit_at_camera(obs)
    except VibrackError:
        return ""
    off = np.linalg.norm(kp[:, :2] - true_kp[:, :2], axis=1)
    last = ""
    if solver.state.frames and solver.last_t is not None:
        prev = np.rad2deg(solver.state.frames[-1].x[0])
        moved = abs(rack_angle_error_deg(theta, prev))
        last = f", {moved:.2f} deg from the last answer ({t_s - solver.last_t:.1f} s before)"
    return (
        f"; fitted anyway {abs(rack_angle_error_deg(theta, truth_deg)):.2f} deg off "
        f"at {rms:.1f} noise sigmas RMS from {int(obs.visible.sum())} seen keypoints{last}, "
        f"detected keypoints {off.min():.0f}-{off.max():.0f} px from the true ones"
    )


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
    c.add_argument(
        "--refiner",
        default=None,
        help="refiner stage ONNX files in order, comma-separated (default: the shipped two)",
    )
    r = sub.add_parser("replay", help="the robust solver over a cache, scored as vibrack evaluate")
    r.add_argument("cache", type=Path)
    r.add_argument("--no-placement", action="store_true", help="the ablation")
    r.add_argument("--worst", type=int, default=6, help="list this many worst frames")
    r.add_argument("--scenario", type=Path, default=None, help="the scenario the cache came from")
    r.add_argument("--no-second-look", action="store_true", help="refused frames stay refused")
    r.add_argument(
        "--looks",
        type=int,
        default=None,
        help="try only the first N further looks of a refused frame (1: the mirrored one alone)",
    )
    r.add_argument(
        "--live-start-up",
        action="store_true",
        help="a camera's first answers as given live (not answered again once it is known)",
    )
    r.add_argument("--holds", action="store_true", help="also every vibration cycle's hold")
    r.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a SolverConfig field (a number)")  # fmt: skip
    t = sub.add_parser("solver-time", help="CPU time of the robust solver alone on a cache")
    t.add_argument("cache", type=Path)
    t.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    if a.cmd == "solver-time":
        if not a.cache.is_file():
            ap.error(f"{a.cache}: no such cache (make one with the cache command)")
        solver_time(a.cache, a.rounds)
        return
    if a.cmd == "cache":
        stages = None if a.refiner is None else tuple(Path(p) for p in a.refiner.split(","))
        for stage in stages or ():
            if not stage.is_file():
                ap.error(f"{stage}: no such refiner stage (train one with vibrack train-refiner)")
        cache(a.seed, a.out, a.runs, a.seconds, a.scenario, a.weights, not a.no_mirror, stages)
    else:
        if not a.cache.is_file():
            ap.error(f"{a.cache}: no such cache (make one with the cache command)")
        from vibrack.geometry.solver_config import config_from_assignments

        try:
            config = config_from_assignments(a.set)
        except ValueError as err:
            ap.error(str(err))
        replay(
            a.cache, not a.no_placement, a.worst, a.scenario, not a.no_second_look,
            not a.live_start_up, a.looks, a.holds, config,
        )  # fmt: skip


if __name__ == "__main__":
    from results import recorded

    with recorded("cached_detections" + (f"_{sys.argv[1]}" if len(sys.argv) > 1 else "")):
        main()
