"""``vibrack evaluate``: simulated runs through the full pipeline, scored like the paper.

For each validation run (a seeded episode; the paper's three runs by default) every
frame's keypoints come from the detector on the rendered frame (or, with
``oracle=True``, from the simulator's ground truth: the ablation), and both the robust
solver and the paper's recipe are run on the same keypoints.  Scored per frame against
the rotator joint:

* Table 1: mean / max / min |error| of theta per run and over all, failure rate, and
  ∠AOB measured with a camera not fitted on that frame (the robust solver's fused one);
* Table 2: one vibration cycle, per phase: true vs estimated per-second angle, and the
  hold precision (max per-second deviation while vibrating);
* Figure 12: error distributions; Figure 17: per-second estimates at several camera rates.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator, AngleResult, CameraPlacement
from vibrack.keypoints import RackObservation
from vibrack.pipeline import (
    MAX_START_UP_HOLD_S,
    StartUpHold,
    guessed_point_weights,
    oracle_keypoints,
    solve_with_second_look,
)
from vibrack.pipeline.sources import SimulatorSource
from vibrack.sim.scenario import Scenario
from vibrack.track import OneEuroAngleFilter, per_second_mean

PAPER_TABLE1 = {"mean": 6.97, "max": 17.0, "failure_rate": 0.003}
PAPER_HOLD_PRECISION_DEG = 2.51
MANUAL_MEAN_DEG = 8.32
NO_RACK = AngleResult.failed("no_rack", "no rack detected in this frame", method="robust")


@dataclass
class FrameScore:
    run: int
    t_s: float
    phase: str
    insertion: int
    truth_deg: float
    robust_deg: float | None
    paper_deg: float | None
    filtered_deg: float | None
    aob_deg: float | None
    reason: str | None
    #: "answered" / "refused" when the robust solver refused the first look and the
    #: detector's mirrored second look was tried (``vibrack.pipeline``), else None
    second_look: str | None = None
    #: the simulator's count of the 10 keypoints not in sight (hidden or outside)
    hidden_keypoints: int | None = None
    #: the first answer (deg) of a camera's start-up frame answered again once the camera
    #: was known (``AngleEstimator.start_up_revisions``), else None
    start_up_first_deg: float | None = None


@dataclass
class RunResult:
    frames: list[FrameScore] = field(default_factory=list)
    seconds: float = 0.0


def evaluate_runs(
    scenario: Scenario,
    runs: int,
    keypoints_from=None,
    progress=None,
    on_frame=None,
    placement: CameraPlacement | None = None,
    revise_start_up: bool = True,
    calibration=None,
    first_episode: int = 0,
) -> RunResult:
    """Score ``runs`` seeded episodes (episode index = run number); ``on_frame(frame,
    keypoints (10, 3) | None, box | None, score)`` sees every frame (e.g. a video), in
    order, once its answer is final; ``placement`` is the camera's installed offset
    given to the robust solver (``vibrack.sim.model.installed_camera_placement``), None
    for the images alone.  ``revise_start_up``: a camera's first frames get the answers
    given once its camera is known, as ``vibrack estimate`` gives them
    (``pipeline.StartUpHold``); False scores the first answers (a live terminal's).
    ``calibration``: the camera's lens given to both solvers (``vibrack.calibration``).
    ``first_episode``: the episode of run 0 (runs are episodes ``first_episode`` on;
    fresh episodes of a scenario whose first ones guided a choice)."""
    out = RunResult()
    t0 = time.perf_counter()
    kp_fn = keypoints_from or oracle_keypoints
    for run in range(runs):
        if hasattr(kp_fn, "reset"):  # each run is another camera: no track carried over
            kp_fn.reset()
        src = SimulatorSource(scenario, episode=first_episode + run)
        robust = AngleEstimator("robust", placement=placement, calibration=calibration)
        paper = AngleEstimator("paper", calibration=calibration)
        hold = StartUpHold(robust, f"run{run}", MAX_START_UP_HOLD_S if revise_start_up else None)
        smooth = OneEuroAngleFilter()

        def score(item, r: AngleResult, run=run, smooth=smooth) -> None:
            frame, kp, box, p = item
            fr = frame.meta["sim"]
            rob = r.angle_deg if r.ok else None
            out.frames.append(
                FrameScore(
                    run,
                    frame.t_s,
                    fr.phase,
                    fr.insertion,
                    fr.angle_deg,
                    rob,
                    p.angle_deg if p is not None and p.ok else None,
                    smooth.update(frame.t_s, rob),
                    r.aob_deg if r.ok else None,
                    r.reason,
                    r.extra.get("second_look"),
                    int((fr.labels.keypoints_2d[:, 2] < 2).sum()),
                    r.extra.get("first_answer_deg"),
                )
            )
            if on_frame:
                on_frame(frame, kp, box, out.frames[-1])

        for frame in src:
            kp, box, _, _ = kp_fn(frame)
            r, p = NO_RACK, None
            if kp is not None:
                H, W = frame.image.shape[:2]
                conf = guessed_point_weights(kp)
                # the paper's recipe has no second look: it answers or fails on the first
                p = paper.solve(RackObservation(kp[:, :2], conf, (W, H)))
                r, looked = solve_with_second_look(robust, kp, frame, kp_fn, f"run{run}")
                if looked is not None:  # the answer came from these: show them
                    kp, box = looked[0], looked[1]
            for item, result in hold.push((frame, kp, box, p), r, frame.t_s):
                score(item, result)
            if progress:
                progress()
        for item, result in hold.flush():
            score(item, result)
    out.seconds = time.perf_counter() - t0
    return out


#: a frame whose rack has this many of its 10 keypoints out of sight (the simulator's
#: visibility: behind a person, a machine, or out of the picture) is "mostly hidden".
#: Behind its own rods a rack hides 2 (median) to 4 (p90) of them (tests/detect/test_visibility.py's
#: fixed frames).
RACK_HIDDEN_AT = 6


def rack_mostly_hidden(f: FrameScore) -> bool:
    """True when the simulator had RACK_HIDDEN_AT or more of the frame's keypoints out of
    sight (False when the count is unknown, e.g. a scored frame built by hand)."""
    return f.hidden_keypoints is not None and f.hidden_keypoints >= RACK_HIDDEN_AT


#: bands of the simulator's count of keypoints out of sight, for the refusals' breakdown:
#: the rack in sight (below RACK_HIDDEN_AT), mostly hidden, and at most two junctions
#: in sight (a known camera needs four points, two on the cuboid: ``SolverConfig``)
SIGHT_BANDS = ((0, RACK_HIDDEN_AT - 1), (RACK_HIDDEN_AT, 7), (8, 10))


def refusals_by_sight(result: RunResult) -> list[dict]:
    """The robust solver's refusals per band of SIGHT_BANDS: for each band, ``hidden``
    ("0-5" ...), ``frames``, ``refused`` and ``reasons`` (reason -> count).  Frames
    without a simulator count (``hidden_keypoints`` None) are in no band."""
    rows = []
    for lo, hi in SIGHT_BANDS:
        fs = [
            f for f in result.frames
            if f.hidden_keypoints is not None and lo <= f.hidden_keypoints <= hi
        ]  # fmt: skip
        refused = [f for f in fs if f.robust_deg is None]
        reasons = Counter(f.reason or "unknown" for f in refused)
        rows.append(
            {
                "hidden": f"{lo}-{hi}",
                "frames": len(fs),
                "refused": len(refused),
                "reasons": dict(sorted(reasons.items())),
            }
        )
    return rows


def abs_err_deg(est, truth):
    return abs(float(rack_angle_error_deg(est, truth)))


def table1(result: RunResult, runs: int) -> list[dict]:
    rows = []
    for run in [*range(runs), None]:
        fs = [f for f in result.frames if run is None or f.run == run]
        row = {"run": "sum" if run is None else run + 1, "frames": len(fs)}
        for method in ("robust", "paper"):
            errs = [
                abs_err_deg(getattr(f, f"{method}_deg"), f.truth_deg)
                for f in fs
                if getattr(f, f"{method}_deg") is not None
            ]
            in_sight = [f for f in fs if not rack_mostly_hidden(f)]
            answered = [f for f in in_sight if getattr(f, f"{method}_deg") is not None]
            row[method] = {
                "mean": float(np.mean(errs)) if errs else None,
                "max": float(np.max(errs)) if errs else None,
                "min": float(np.min(errs)) if errs else None,
                "failure_rate": 1 - len(errs) / max(len(fs), 1),
                # the same over frames where the rack could be seen (RACK_HIDDEN_AT)
                "failure_rate_in_sight": 1 - len(answered) / max(len(in_sight), 1),
            }
        aob = [abs(f.aob_deg - 90.0) for f in fs if f.aob_deg is not None]
        row["aob_err"] = {
            "mean": float(np.mean(aob)) if aob else None,
            "max": float(np.max(aob)) if aob else None,
        }
        rows.append(row)
    return rows


def table2(result: RunResult) -> dict:
    """The first complete vibration cycle of run 1, per phase (per-second means)."""
    fs = [f for f in result.frames if f.run == 0]
    cycles = sorted({f.insertion for f in fs if f.phase == "pull_out"})
    target = cycles[0] if cycles else fs[0].insertion
    cyc = [f for f in fs if f.insertion == target]
    rows = []
    for phase in ("move", "stop", "insert", "vibrate", "pull_out"):
        ph = [f for f in cyc if f.phase == phase]
        if not ph:
            continue
        t = [f.t_s for f in ph]
        true_s = per_second_mean(t, [f.truth_deg for f in ph])
        est_s = per_second_mean(t, [f.robust_deg for f in ph])
        est_mean = [s.angle_deg for s in est_s if s.frames]
        rows.append(
            {
                "phase": phase,
                "true_deg": float(np.mean([s.angle_deg for s in true_s])),
                "estimated_deg": float(np.mean(est_mean)) if est_mean else None,
                "seconds": len(true_s),
            }
        )
    hold = [f for f in cyc if f.phase == "vibrate"]

    def worst(values) -> float | None:
        """Max |per-second mean - truth| over the hold's seconds (None if none)."""
        dev = hold_deviations_deg(hold, values)
        return float(max(abs(d) for d in dev)) if dev else None

    return {
        "insertion": target,
        "phases": rows,
        # the paper's figure: per-second means of the frames' own angles
        "hold_precision_deg": worst([f.robust_deg for f in hold]),
        # ours: per-second means of the 1-euro-filtered angles (the pipeline's output)
        "hold_precision_filtered_deg": worst([f.filtered_deg for f in hold]),
    }


def hold_deviations_deg(hold: list[FrameScore], values) -> list[float]:
    """Per-second mean of ``values`` (one per frame of ``hold``, None where refused) minus
    that second's true mean, wrapped to the rack angle's period (deg, signed), for each
    second of the hold with an answer."""
    t = [f.t_s for f in hold]
    true_s = {s.second: s.angle_deg for s in per_second_mean(t, [f.truth_deg for f in hold])}
    return [
        float(rack_angle_error_deg(s.angle_deg, true_s[s.second]))
        for s in per_second_mean(t, values)
        if s.frames
    ]


def fps_study(result: RunResult, rates=(1.0, 2.0)) -> dict[float, list[tuple[int, float, float]]]:
    """Per-second (second, true, estimated) at several camera rates, sub-sampling run 1's frames."""
    fs = [f for f in result.frames if f.run == 0]
    t = np.array([f.t_s for f in fs])
    out = {}
    base = 1 / np.median(np.diff(t)) if len(t) > 1 else 2.0
    for rate in rates:
        step = max(int(round(base / rate)), 1)
        sub = fs[::step]
        ts = [f.t_s for f in sub]
        true_s = {s.second: s.angle_deg for s in per_second_mean(ts, [f.truth_deg for f in sub])}
        out[rate] = [
            (s.second, true_s[s.second], s.angle_deg)
            for s in per_second_mean(ts, [f.robust_deg for f in sub])
            if s.frames
        ]
    return out
