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


def model_yaml(name: str) -> Path:
    """Path of a shipped model YAML, e.g. ``yolov8n-pose-lska`` or ``yolov8n-pose``."""
    path = MODELS_DIR / (name if name.endswith(".yaml") else f"{name}.yaml")
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in MODELS_DIR.glob("*.yaml")))
        raise FileNotFoundError(f"no model {name!r}: choose one of {known}")
    return path
