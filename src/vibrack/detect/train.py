"""Training LSKA-YOLOv8-Pose (or the plain baseline) with Ultralytics, offline.

``train_pose(data, model=...)`` builds the model from our YAML (no pretrained
download), trains seeded and offline (YOLO_OFFLINE, a local font, ``amp=False`` so no
AMP check download) and returns the run folder with ``weights/best.pt``.  Fine-tuning
on a user's images: ``weights=`` an earlier ``best.pt``.  Resuming an interrupted run:
``resume=True`` with ``weights=`` its ``last.pt``.

Augmentation: left-right flips stay on, with ``flip_idx`` swapping left and right
points: the mirror image of a rack at theta is a rack at -theta, labelled by the same
rule (tested in tests/detect/test_flip.py).  Up-down flips and mosaic rotations stay off:
a rack never hangs upside down, and the vertical direction carries the angle's sign.
The look augmentation (``detect/augment.py``: greyscale, full hue, channel order, light,
blur, noise, downscaling, JPEG) goes in as Ultralytics' ``augmentations``; ``look=NONE``
trains as the models before it were trained.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vibrack.detect.augment import DEFAULT, LookAugmentation, look_transforms
from vibrack.detect.register import model_yaml, offline_ultralytics, register

#: training defaults that fit the rack and a CPU (override any by keyword)
DEFAULTS: dict[str, Any] = {
    "epochs": 30,
    "imgsz": 320,
    "batch": 16,
    "workers": 0,
    "amp": False,
    "device": "cpu",
    "seed": 0,
    "deterministic": True,
    "fliplr": 0.5,
    "flipud": 0.0,
    "degrees": 0.0,
    "mosaic": 0.5,
    "close_mosaic": 5,
    "plots": False,
    "pretrained": False,
    "patience": 100,
    "verbose": False,
}


def train_args(fine_tuning: bool, overrides: dict | None = None) -> dict[str, Any]:
    """Ultralytics' train() arguments.  ``pretrained=False`` keeps it from fetching
    weights when training from YAML, but it also makes train() rebuild the model from
    scratch and drop weights given with ``load()``: a fine-tuning run must not pass it."""
    args = {**DEFAULTS, **(overrides or {})}
    if fine_tuning:
        args["pretrained"] = True  # seed from the loaded weights (nothing is downloaded)
    return args


def train_pose(
    data: str | Path,
    model: str = "yolov8n-pose-lska",
    weights: str | Path | None = None,
    project: str | Path = "runs/pose",
    name: str = "train",
    resume: bool = False,
    look: LookAugmentation = DEFAULT,
    **overrides: Any,
) -> Path:
    """Train and return the run directory (``weights/best.pt``, ``weights/last.pt``, results.csv).

    Args:
        data: an Ultralytics pose data.yaml (e.g. from ``vibrack simulate``).
        model: a model YAML name from ``vibrack/detect/models`` or a path.
        weights: start from these weights (fine-tuning) instead of from scratch.
        resume: continue the run that wrote ``weights`` (its ``last.pt``; its
            augmentations are restored from the checkpoint).
        look: the look augmentation (``NONE``: Ultralytics' own colour jitter only).
    """
    offline_ultralytics()
    register()
    from ultralytics import YOLO

    if resume:
        if weights is None:
            raise ValueError("resume needs weights= the interrupted run's last.pt")
        yolo = YOLO(str(weights))
        yolo.train(resume=True)
        return Path(yolo.trainer.save_dir)
    cfg = Path(model) if Path(model).suffix == ".yaml" else model_yaml(model)
    yolo = YOLO(str(cfg), task="pose")
    if weights is not None:
        yolo = yolo.load(str(weights))
    args = train_args(weights is not None, overrides)
    if look.active:
        args["augmentations"] = look_transforms(look)
    yolo.train(
        data=str(data), project=str(Path(project).resolve()), name=name, exist_ok=True, **args
    )
    return Path(yolo.trainer.save_dir)
