"""The model card of an adapted detector (``vibrack adapt``'s last step).

Written from the run's state alone (``OUT/adapt.json``: the plan and each step's
result), so it says exactly what was trained on what and what it measured; every figure
in it comes from the ``evaluate`` step.
"""

from __future__ import annotations

import math
from pathlib import Path

ROWS = (
    ("shipped", "shipped detector"),
    ("adapted_float", "adapted, float"),
    ("adapted_int8", "adapted, 8-bit"),
)


def _fmt(x: float, digits: int = 3) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def write_card(state: dict, path: Path) -> Path:
    """Write ``path`` (Markdown) from an adaptation run's state; returns ``path``."""
    plan, done = state["plan"], state["done"]
    imp, data, ev = done["import"], done["data"], done["evaluate"]
    refiner = done["refiner"]
    default = Path(ev["default_pose"]).name
    models = Path(path).parent
    pseudo = done.get("pseudo", {})
    source = (
        f"pseudo-labels of `{plan['video']}` ({pseudo['labelled']} frames the shipped "
        f"pipeline was sure of, of {pseudo['frames']} read; the solver's reprojection of the "
        "fitted rack, no hand label: the held-out figures below measure agreement with "
        "those, not with the truth)"
        if pseudo.get("used")
        else f"`{plan['coco']}` (images in `{plan['images']}`)"
    )
    lines = [
        "# Adapted detector: model card",
        "",
        "Made by `vibrack adapt` from a site's labelled frames; every figure below is from",
        "its evaluation step (`adapt.json` beside the run holds the raw numbers).",
        "",
        "## Data",
        "",
        f"- Labels: {source}: {imp['imported']} racks "
        f"imported of {imp['labels']} labels on {imp['images']} images, {imp['problems']} "
        "problems (listed in `site/import_report.txt`; a faulty label is left out, never fixed).",
        f"- Split: {imp['train_frames']} site frames for training, {imp['val_frames']} held out "
        f"for the figures (share {plan['val_fraction']}, seed {plan['seed']}).",
        f"- Mixed in: {data['sim_train']} simulated frames"
        + (f" from `{plan['sim']}`" if plan["sim"] else " (no `--sim` folder given)")
        + ".",
        "",
        "## Training",
        "",
        f"- Pose model: fine-tuned from `{plan['base_pose']}`, {plan['epochs']} epochs on rack "
        f"crops of {plan['imgsz']} px (batch {plan['batch']}), exported at {plan['export_imgsz']} px.",
        f"- Patch stages (coarse, fine, visibility): each fine-tuned from the shipped stage, "
        f"{plan['refiner_epochs']} epochs.",
        "- Look augmentation (probabilities and ranges, `vibrack.detect.augment`): "
        + ", ".join(f"{k} {v}" for k, v in plan["look"].items())
        + ".",
        f"- Refiner validation after training: coarse {_fmt(refiner['coarse']['val_err_px'], 2)} px, "
        f"fine {_fmt(refiner['fine']['val_err_px'], 2)} px (from "
        f"{_fmt(refiner['coarse']['val_err_px_start'], 2)} / {_fmt(refiner['fine']['val_err_px_start'], 2)} px "
        "before the pass); visibility: visible called visible "
        f"{_fmt(refiner['visibility']['val_visible_called_visible'])}, occluded called occluded "
        f"{_fmt(refiner['visibility']['val_occluded_called_occluded'])}.",
        "",
        f"## Figures on the {imp['val_frames']} held-out site frames (track and crop, all stages)",
        "",
        "| detector | AP50 | AP50-95 | AR | keypoint error px | ms a frame |",
        "|---|---|---|---|---|---|",
    ]
    for key, label in ROWS:
        if key in ev["scores"]:
            s = ev["scores"][key]
            lines.append(
                f"| {label} | {_fmt(s['ap50'])} | {_fmt(s['ap50_95'])} | {_fmt(s['ar'])} | "
                f"{_fmt(s['kpt_err_px'], 2)} | {_fmt(s['latency_ms'], 1)} |"
            )
    lines += [
        "",
        f"Default pose model: `{default}` (the 8-bit form is kept unless it loses more than "
        "5 % keypoint error or 0.01 AP50 to the float one).",
        "",
        "## Use",
        "",
        "```bash",
        f"vibrack estimate VIDEO --weights {models / default} \\",
        f"    --refiner {','.join(str(models / f) for f in ('rack_refine.onnx', 'rack_refine_fine.onnx', 'rack_visibility.onnx'))}",
        "```",
        "",
        "A few held-out frames are a small sample: check the figures again on a longer",
        "labelled clip of the site before relying on them.",
        "",
    ]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
