"""Write weights/MODEL_CARD.md from measurements (so every number in it has a command).

    python benchmarks/model_card.py --run runs/pose/train --heldout data/sim_val \
        --train-data data/sim_train --out weights

Copies the run's best.pt, exports it to ONNX (weights/rack_pose.onnx), evaluates it on the
held-out simulated set whole-frame and track-and-crop, and writes the card.
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path

import yaml

from vibrack.detect.evaluate import evaluate_detector, to_onnx


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--run",
        type=Path,
        required=True,
        help="Ultralytics run folder (weights/best.pt, args.yaml)",
    )
    ap.add_argument(
        "--heldout", type=Path, required=True, help="held-out data set (seeds training never saw)"
    )
    ap.add_argument(
        "--train-data", type=Path, required=True, help="the training data set (for its scenario)"
    )
    ap.add_argument("--out", type=Path, default=Path("weights"))
    ap.add_argument("--status", default="work in progress: below the issue's targets")
    ap.add_argument(
        "--start",
        default="from YAML (no pretrained weights)",
        help="where the run started, e.g. 'fine-tuned from the 16-epoch weights'",
    )
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    args = yaml.safe_load((a.run / "args.yaml").read_text())
    rows = list(csv.DictReader((a.run / "results.csv").open()))
    pt = a.out / "rack_pose.pt"
    shutil.copyfile(a.run / "weights" / "best.pt", pt)
    onnx = to_onnx(pt, int(args["imgsz"]))
    full = evaluate_detector(a.heldout, onnx, quiet=True)
    track = evaluate_detector(a.heldout, onnx, quiet=True, track=True)
    train_scn = (
        yaml.safe_load((a.train_data / "scenario.yaml").read_text())
        if (a.train_data / "scenario.yaml").exists()
        else {}
    )
    held_scn = (
        yaml.safe_load((a.heldout / "scenario.yaml").read_text())
        if (a.heldout / "scenario.yaml").exists()
        else {}
    )
    hours = float(rows[-1]["time"]) / 3600 if rows else float("nan")
    card = f"""# Model card: rack_pose (LSKA-YOLOv8{Path(args["model"]).stem[6]}-Pose, 10 rack keypoints)

Status: **{a.status}**.

| | |
|---|---|
| architecture | `{Path(args["model"]).name}` (vibrack/detect/models), {full["params_m"]:.2f} M parameters |
| files | `rack_pose.pt` (Ultralytics, for fine-tuning), `rack_pose.onnx` ({full["size_mb"]:.1f} MB, input {full["imgsz"]} px) |
| training data | `vibrack simulate` seed {train_scn.get("seed")}, {train_scn.get("sequences")} sequences x {train_scn.get("frames")} frames, then `datasets/crops.py` (crops around the rack + 30 % whole frames, {args["imgsz"]} px) |
| training | {a.start}, {len(rows)} epochs, batch {args["batch"]}, seed {args["seed"]}, {args["device"]}, {hours:.2f} h; flips left-right with flip_idx |
| held-out set | `vibrack simulate` seed {held_scn.get("seed")} ({full["images"]} frames, 640 x 640, camera jitter and light never seen in training) |

## Metrics on the held-out set (`vibrack evaluate-detector --data HELDOUT --weights rack_pose.onnx [--track] --json`)

| mode | AP50 | AP50-95 | AR | keypoint error px (visible) | latency ms (ONNX Runtime, {full["threads"]} threads) |
|---|---|---|---|---|---|
| whole frame | {full["ap50"]:.3f} | {full["ap50_95"]:.3f} | {full["ar"]:.3f} | {full["kpt_err_px"]:.2f} | {full["latency_ms"]:.1f} |
| track and crop | {track["ap50"]:.3f} | {track["ap50_95"]:.3f} | {track["ar"]:.3f} | {track["kpt_err_px"]:.2f} | {track["latency_ms"]:.1f} |

OKS with `vibrack.rack.KPT_OKS_SIGMAS`; the keypoint error is over visible (v = 2) points of
racks matched at OKS >= 0.5. Targets (issue "The keypoint detector"): AP50 >= 0.95 and <= 2 px.

Made by `python benchmarks/model_card.py --run {a.run} --heldout {a.heldout} --train-data {a.train_data} --start "{a.start}"`.
"""
    (a.out / "MODEL_CARD.md").write_text(card)
    print(card)


if __name__ == "__main__":
    main()
