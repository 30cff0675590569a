"""``vibrack evaluate-looks``: the look benchmark, a fixed suite of picture conditions.

Each condition is the plain look with one change a site camera brings (in the spirit
of Hendrycks & Dietterich's corruption suite): IR night, a hue shift, each rack paint,
dusk, night under floodlights, fog, rain, motion blur, an RTSP stream's JPEG, a wide
lens; ``randomised``, everything ``vibrack simulate`` draws at once; and ``cycles``,
the plain look path traced by Blender Cycles (``sim.cycles``; needs ``bpy``). Each is rendered from seeds reserved for it: ``split="test"`` from
``TEST_SEED`` up, ``"val"`` from ``VAL_SEED`` up. **No training scenario may use seeds
96 000-97 999**; choices (a training mix, a schedule) are made on ``val``, never on
``test``.

Per condition, every frame goes once through the deployed pipeline (tracked detector,
refiner, robust solver, further looks; the installed camera placement given, as
``vibrack evaluate`` does), and is scored:

* detection: AP50, AP50-95 (OKS, ``detect.metrics``) of the pipeline's one rack a frame,
  scored by its mean keypoint confidence, and the pixel error of the visible keypoints
  of matched racks;
* end to end: the angle's mean / max |error| over answered frames, the share of frames
  with the rack in sight (its box labelled) that were refused, and the share of those
  answered more than ``FAR_OFF_DEG`` off.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.detect.metrics import ImageResult, score_keypoints
from vibrack.sim.scenario import PAINTS, Scenario

TEST_SEED = 97_000
VAL_SEED = 96_000
#: an answer this far off counts as wrong (a rod's footprint on the wrong cells)
FAR_OFF_DEG = 10.0

#: name -> the look's fields (on the plain look); one place, in a fixed order
CONDITIONS: dict[str, dict] = {
    "clean": {},
    "ir_night": {"lights": ["night"], "ir_at_night": 1.0},
    "greyscale": {"camera_effects": {"ir_night_probability": 1.0}},
    "hue_shift_90": {"camera_effects": {"hue_shift_deg": [90, 90]}},
    **{f"paint_{p}": {"rack_paints": [p]} for p in PAINTS},
    "dusk": {"lights": ["dusk"]},
    "night_floodlights": {"lights": ["night"], "ir_at_night": 0.0},
    "fog": {"camera_effects": {"haze_probability": 1.0, "haze_per_m": [0.06, 0.12]}},
    "rain": {"camera_effects": {"rain_probability": 1.0, "rain_streaks": [6, 12]}},
    "motion_blur": {"camera_effects": {"motion_blur_px": [6, 10], "vibration_blur_px": [10, 14]}},
    "jpeg_q15": {"camera_effects": {"jpeg_quality": [15, 15]}},
    "lens_distortion": {"camera_effects": {"distortion_k1": [-0.25, -0.25]}},
    # the same lens, its calibration given to the solvers (vibrack calibrate-camera)
    "lens_calibrated": {"camera_effects": {"distortion_k1": [-0.25, -0.25]}},
    "randomised": {"preset": "randomised"},  # all of it at once, as vibrack simulate draws
    "cycles": {},  # the plain look, path traced (SCENARIO_FIELDS)
}
#: conditions whose camera calibration the solvers are given
CALIBRATED = ("lens_calibrated",)
#: conditions rendered from another's seeds (the same episodes, compared in pairs)
SAME_EPISODES = {"lens_calibrated": "lens_distortion"}
#: conditions that change the scenario beyond its look
SCENARIO_FIELDS: dict[str, dict] = {"cycles": {"renderer": "cycles", "cycles_samples": 16}}
#: Cycles costs seconds a frame on a CPU: its condition renders at most this many frames
#: a run (``benchmarks/bench_cycles.py``)
CYCLES_MAX_FRAMES = 24


def condition_scenario(
    name: str, split: str = "test", frames: int = 60, base: Scenario | None = None
) -> Scenario:
    """The scenario of one condition: its look on ``base`` (the defaults), its seed.

    Raises:
        KeyError: an unknown condition (its message lists them)."""
    if name not in CONDITIONS:
        raise KeyError(f"no look condition {name!r}; choose from {', '.join(CONDITIONS)}")
    if split not in ("test", "val"):
        raise ValueError(f"split {split!r}: give 'test' or 'val'")
    same_as = SAME_EPISODES.get(name, name)
    seed = (TEST_SEED if split == "test" else VAL_SEED) + list(CONDITIONS).index(same_as)
    data = (base or Scenario()).model_dump(mode="json")
    extra = SCENARIO_FIELDS.get(name, {})
    if extra.get("renderer") == "cycles":
        frames = min(frames, CYCLES_MAX_FRAMES)
    data.update(seed=seed, frames=frames, look={"preset": "plain", **CONDITIONS[name]}, **extra)
    return Scenario.model_validate(data)


def condition_calibration(sc: Scenario, runs: int, first_episode: int = 0):
    """The camera calibration of a condition's episodes (one lens for all its runs: the
    condition fixes it), as ``vibrack calibrate-camera`` would measure it."""
    from vibrack.calibration import CameraCalibration
    from vibrack.sim.look import draw_look

    looks = [draw_look(sc, first_episode + run) for run in range(runs)]
    lenses = {lk.camera.lens for lk in looks}
    if len(lenses) != 1:
        raise ValueError("a calibrated condition must give every run the same lens")
    lk = looks[0]
    return CameraCalibration(lk.width, lk.height, lk.intrinsics.K, lk.camera.lens)


def score_condition(frames: list[dict]) -> dict:
    """The row of one condition from its frames' records (``record_frame``)."""
    images = [f["image_result"] for f in frames]
    det = score_keypoints(images) if images else None
    in_sight = [f for f in frames if f["in_sight"]]
    answered = [f for f in frames if f["error_deg"] is not None]
    errors = np.array([f["error_deg"] for f in answered]) if answered else np.zeros(0)
    refused = sum(f["error_deg"] is None for f in in_sight)
    far = sum(f["error_deg"] is not None and f["error_deg"] > FAR_OFF_DEG for f in in_sight)
    n = max(len(in_sight), 1)
    return {
        "frames": len(frames),
        "in_sight": len(in_sight),
        "ap50": None if det is None else det.ap50,
        "ap50_95": None if det is None else det.ap50_95,
        "kpt_err_px": None if det is None or not np.isfinite(det.kpt_err_px) else det.kpt_err_px,
        "angle_mean_deg": float(errors.mean()) if len(errors) else None,
        "angle_max_deg": float(errors.max()) if len(errors) else None,
        "refused_in_sight_pct": 100.0 * refused / n,
        "far_off_pct": 100.0 * far / n,
    }


def record_frame(frame, kp, box, score) -> dict:
    """What the benchmark keeps of one frame (``evaluate_runs``'s ``on_frame``)."""
    fr = frame.meta["sim"]
    lab = fr.labels
    gt = np.zeros((0, 10, 3))
    area = np.zeros(0)
    if lab.box_xyxy is not None:
        x0, y0, x1, y1 = lab.box_xyxy
        gt, area = lab.keypoints_2d[None], np.array([(x1 - x0) * (y1 - y0)])
    pred, conf = np.zeros((0, 10, 3)), np.zeros(0)
    if kp is not None:
        pred, conf = np.asarray(kp)[None], np.array([float(np.mean(np.asarray(kp)[:, 2]))])
    err = None
    if score.robust_deg is not None:
        err = float(abs(rack_angle_error_deg(score.robust_deg, score.truth_deg)))
    return {
        "image_result": ImageResult(gt, area, pred, conf),
        "in_sight": lab.box_xyxy is not None,
        "error_deg": err,
    }


def evaluate_looks(
    keypoints_from,
    conditions: list[str],
    split: str = "test",
    frames: int = 60,
    runs: int = 1,
    progress=None,
    on_example=None,
    first_episode: int = 0,
) -> dict[str, dict]:
    """{condition: row} (``score_condition``) for each condition, in order;
    ``on_example(name, frame)`` sees each condition's first frame (a contact sheet);
    ``first_episode``: each condition's runs are its episodes from this one on."""
    from vibrack.evaluate.run import evaluate_runs
    from vibrack.sim.model import installed_camera_placement

    rows = {}
    for name in conditions:
        sc = condition_scenario(name, split, frames)
        kept: list[dict] = []

        def on_frame(frame, kp, box, score, kept=kept, name=name):
            if not kept and on_example is not None:
                on_example(name, frame)
            kept.append(record_frame(frame, kp, box, score))

        evaluate_runs(sc, runs, keypoints_from, progress=progress, on_frame=on_frame,
                      first_episode=first_episode,
                      placement=installed_camera_placement(sc),
                      calibration=condition_calibration(sc, runs, first_episode) if name in CALIBRATED else None)  # fmt: skip
        rows[name] = score_condition(kept)
    return rows


COLUMNS = (
    ("condition", None), ("AP50", "ap50"), ("AP50-95", "ap50_95"), ("keypoint px", "kpt_err_px"),
    ("angle mean °", "angle_mean_deg"), ("angle max °", "angle_max_deg"),
    ("refused in sight %", "refused_in_sight_pct"), (f"answered > {FAR_OFF_DEG:.0f}° off %", "far_off_pct"),
)  # fmt: skip


def table_markdown(rows: dict[str, dict]) -> str:
    """The benchmark's table (Markdown)."""

    def cell(v, key):
        if v is None:
            return "–"
        return f"{v:.2f}" if key in ("ap50", "ap50_95") else f"{v:.1f}"

    lines = ["| " + " | ".join(c for c, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for name, r in rows.items():
        lines.append("| " + " | ".join([name] + [cell(r[k], k) for _, k in COLUMNS[1:]]) + " |")
    return "\n".join(lines)


def write_results(rows: dict[str, dict], out: Path, meta: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "looks.json").write_text(json.dumps({**meta, "conditions": rows}, indent=2))
    (out / "looks.md").write_text(table_markdown(rows) + "\n")
