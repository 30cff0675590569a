"""Ultralytics set up for our models: LSKA registered, offline, model YAMLs found.

``register`` (defined beside the classes, ``vibrack.detect.lska``) makes ``LSKA`` and
``SPPF_LSKA`` valid names in model YAMLs.  Modules Ultralytics does
not know get their arguments as written and keep the input's channel count, so our
YAMLs spell the channels out per scale (``models/``).  Checkpoints pickle the classes by
their path (``vibrack.detect.lska.LSKA``), which imports this package on load.
"""

from __future__ import annotations

import os
from pathlib import Path

from vibrack.detect.lska import register  # noqa: F401  (the name callers use)

MODELS_DIR = Path(__file__).parent / "models"


def offline_ultralytics() -> None:
    """Keep Ultralytics off the network: YOLO_OFFLINE, no AMP check download, and a local
    font in its config dir (matplotlib's DejaVu Sans, under the name it looks for)."""
    os.environ.setdefault("YOLO_OFFLINE", "1")
    from matplotlib import font_manager
    from ultralytics.utils import USER_CONFIG_DIR

    for name in ("Arial.ttf", "Arial.Unicode.ttf"):
        target = Path(USER_CONFIG_DIR) / name
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(Path(font_manager.findfont("DejaVu Sans")).read_bytes())


#: today's Ultralytics peers, built from Ultralytics' own YAML (its scale read from the
#: name); the data set's kpt_shape and class count replace the YAML's COCO ones
ULTRALYTICS_PEERS = ("yolo11n-pose", "yolo11s-pose", "yolo11m-pose")


def model_yaml(name: str) -> Path | str:
    """Path of a shipped model YAML, e.g. ``yolov8n-pose-lska`` or ``yolov8n-pose``, or the
    name Ultralytics resolves in its own package for a peer (``yolo11n-pose.yaml``)."""
    stem = name.removesuffix(".yaml")
    if stem in ULTRALYTICS_PEERS:
        return f"{stem}.yaml"
    path = MODELS_DIR / f"{stem}.yaml"
    if not path.is_file():
        known = ", ".join([*sorted(p.stem for p in MODELS_DIR.glob("*.yaml")), *ULTRALYTICS_PEERS])
        raise FileNotFoundError(f"no model {name!r}: choose one of {known}")
    return path
