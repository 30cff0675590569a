"""``vibrack simulate``: run episodes and write a labelled data set with ground truth.

Writes (docs/simulator.md lists every field)::

    DIR/data.yaml, DIR/images/{train,val}/*.jpg, DIR/labels/{train,val}/*.txt,
    DIR/annotations.json (COCO keypoints), DIR/ground_truth.jsonl,
    DIR/video.mp4 (with --video),
    DIR/scenario.yaml (the settings used, for provenance)

Split: with several sequences the last ``val_fraction`` of them are validation
(a detector must not see the validation camera jitter and light); with one, the last
``val_fraction`` of its frames.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import yaml
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from vibrack.datasets.coco import CocoWriter
from vibrack.datasets.yolo import label_line, write_data_yaml
from vibrack.sim.episode import Episode, SimFrame
from vibrack.sim.scenario import Scenario


def split_of(scenario: Scenario, sequence: int, frame: int) -> str:
    """'train' or 'val' for a frame (see the module docstring)."""
    if scenario.sequences > 1:
        n_val = int(math.ceil(scenario.sequences * scenario.val_fraction))
        return "val" if sequence >= scenario.sequences - n_val else "train"
    n_val = int(math.ceil(scenario.frames * scenario.val_fraction))
    return "val" if frame >= scenario.frames - n_val else "train"


def ground_truth_record(fr: SimFrame, image_rel: str, split: str) -> dict:
    lab, cam = fr.labels, fr.camera
    return {
        "image": image_rel,
        "split": split,
        "sequence": fr.sequence,
        "frame": fr.index,
        "t": fr.t_s,
        "phase": fr.phase,
        "insertion": fr.insertion,
        "camera": cam.name,
        "image_size": [cam.width, cam.height],
        "K": cam.intrinsics.K.tolist(),
        # OpenCV's [k1, k2, p1, p2, k3] of the lens the labels are projected through
        "distortion": [0.0] * 5 if cam.lens is None else cam.lens.coefficients.tolist(),
        "camera_R_wc": cam.R_wc.tolist(),
        "camera_centre_m": cam.centre.tolist(),
        "angle_deg": fr.angle_deg,
        "sensor_angle_deg": fr.sensors.rack_angle_deg,
        "keypoints_2d": [[float(x), float(y), int(v)] for x, y, v in lab.keypoints_2d],
        "keypoints_3d_cam": lab.keypoints_3d_cam.tolist(),
        "box_xyxy": None if lab.box_xyxy is None else lab.box_xyxy.tolist(),
        "rods_world": fr.rods_world.tolist(),
        "joints_deg": fr.joints_deg,
        "sensors": fr.sensors.to_record(),
        "sensors_true": fr.sensors_true.to_record(),
        "look": fr.look,  # the episode's drawn look (sim.look), None: plain
    }


def simulate(scenario: Scenario, out: Path, video: bool = False, quiet: bool = False) -> dict:
    """Run ``scenario.sequences`` episodes of ``scenario.frames`` frames into ``out``.

    Returns a summary: frames per split, labelled racks, seconds, frames per second.
    """
    import time

    out = Path(out)
    for split in ("train", "val"):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    (out / "scenario.yaml").write_text(
        yaml.safe_dump(scenario.model_dump(mode="json"), sort_keys=False)
    )
    coco = CocoWriter()
    total = scenario.sequences * scenario.frames
    counts = {"train": 0, "val": 0, "racks": 0}
    writer = None
    t0 = time.perf_counter()
    quality = [int(cv2.IMWRITE_JPEG_QUALITY), scenario.jpeg_quality]
    columns = (TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with (
        (out / "ground_truth.jsonl").open("w") as gt,
        Progress(*columns, disable=quiet) as progress,
    ):
        task = progress.add_task("frames", total=total)
        n = 0
        for s in range(scenario.sequences):
            episode = Episode(scenario, s)
            try:
                for fr in episode.frames(scenario.frames):
                    split = split_of(scenario, s, fr.index)
                    name = f"{fr.sequence}_{fr.index:06d}"
                    rel = f"images/{split}/{name}.jpg"
                    bgr = cv2.cvtColor(fr.image, cv2.COLOR_RGB2BGR)
                    cv2.imwrite(str(out / rel), bgr, quality)
                    W, H = fr.camera.width, fr.camera.height
                    lab = fr.labels
                    with (out / "labels" / split / f"{name}.txt").open("w") as fh:
                        if lab.box_xyxy is not None:
                            fh.write(label_line(lab.box_xyxy, lab.keypoints_2d, W, H) + "\n")
                            counts["racks"] += 1
                    coco.add(rel, W, H, lab.box_xyxy, lab.keypoints_2d)
                    gt.write(json.dumps(ground_truth_record(fr, rel, split)) + "\n")
                    counts[split] += 1
                    if video:
                        if writer is None:
                            writer = cv2.VideoWriter(
                                str(out / "video.mp4"),
                                cv2.VideoWriter_fourcc(*"mp4v"),
                                scenario.fps,
                                (W, H),
                            )
                        writer.write(bgr)
                    n += 1
                    progress.advance(task)
            finally:
                episode.close()
    if writer is not None:
        writer.release()
    coco.write(out / "annotations.json")
    write_data_yaml(out)
    seconds = time.perf_counter() - t0
    return {
        **counts,
        "frames": n,
        "seconds": seconds,
        "fps": n / seconds if seconds > 0 else float("nan"),
    }
