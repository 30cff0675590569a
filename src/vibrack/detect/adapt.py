"""``vibrack adapt``: from a site's own labelled frames to a deployable detector.

The path a user takes whose camera the shipped models have not seen (another paint,
an IR camera, another lens): label a few dozen to a few hundred frames in CVAT or
Label Studio, export COCO keypoints, and run one command.  Its steps, in order, each
recorded in ``OUT/adapt.json`` when it is done, so that a run stopped at any point
goes on where it stopped when given the same command again (the pose model's training
resumes from its ``last.pt``):

0. ``pseudo`` (with ``--video`` instead of ``--coco``): pseudo-labels from the site's
   own video (``detect.pseudo_labels``: the frames the shipped pipeline is sure of,
   labelled with the solver's reprojection of the fitted rack), written as COCO.
1. ``import``: the COCO file through the validating importer (``datasets.importers``;
   every bad label listed in ``OUT/site/import_report.txt``), images made JPEG.
2. ``data``: the training frames: the site's train split mixed with simulated frames
   (``--sim``, ``sim_per_site`` of them per site frame), validation = the site's val
   split only (the figures that matter are the site camera's); and their rack crops
   (``datasets.crops``), the pose model's input at run time.
3. ``pose``: the pose model fine-tuned from the shipped one, with the look augmentation.
4. ``refiner``: the three patch stages fine-tuned from the shipped ones, same frames,
   same augmentation.
5. ``export`` and 6. ``quantize``: ONNX (box decoding rewritten) and its 8-bit form,
   calibrated on the training frames.
7. ``evaluate``: the shipped detector and the adapted one (float and 8-bit) on the
   site's val split, track and crop as at run time; the 8-bit form stays the default
   if it is within ``INT8_TOLERANCE`` of the float one.
8. ``card``: ``OUT/models/MODEL_CARD.md``: data, augmentation, settings, figures.

Result: ``OUT/models/`` holds the pose model (float and 8-bit) and the three stages,
used as ``--weights OUT/models/rack_pose_int8.onnx --refiner OUT/models/rack_refine.onnx,
OUT/models/rack_refine_fine.onnx,OUT/models/rack_visibility.onnx``.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from vibrack.datasets.yolo import SPLITS, write_data_yaml
from vibrack.detect.augment import DEFAULT, LookAugmentation, look_augmentation_from
from vibrack.detect.onnx_detector import DetectorError

STEPS = ("pseudo", "import", "data", "pose", "refiner", "export", "quantize", "evaluate", "card")
STAGE_FILES = ("rack_refine.onnx", "rack_refine_fine.onnx", "rack_visibility.onnx")
#: the 8-bit model is kept as the default while its keypoint error is at most this
#: factor of the float model's and its AP50 at most 0.01 below it
INT8_TOLERANCE = 1.05
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class AdaptPlan:
    """What one adaptation run does; stored in ``OUT/adapt.json`` so that a rerun can
    tell a resumed run from another one.

    ``sim_per_site``: simulated training frames per site training frame (from ``sim``,
    a ``vibrack simulate`` folder; 0 or no ``sim``: site frames only).
    ``labelling_looks``: the all-looks detector's folder chosen beside the base model per
    camera while the video is labelled (``pipeline.detector_choice``), or None.  ``epochs``: the
    pose model's; ``refiner_epochs``: each patch stage's.  ``imgsz``: training crop side,
    ``export_imgsz``: the run-time model's input (pixels)."""

    coco: str | None = None
    images: str | None = None
    video: str | None = None
    sim: str | None = None
    sim_per_site: float = 1.0
    base_pose: str = "weights/rack_pose.pt"
    base_stages: tuple[str, ...] = tuple(f"weights/{f}" for f in STAGE_FILES)
    labelling_looks: str | None = None
    epochs: int = 30
    refiner_epochs: int = 4
    imgsz: int = 320
    export_imgsz: int = 256
    batch: int = 16
    val_fraction: float = 0.2
    seed: int = 0
    look: dict = field(default_factory=DEFAULT.to_record)

    def __post_init__(self) -> None:
        if (self.coco is None) == (self.video is None):
            raise ValueError(
                "adapt: give hand labels (--coco FILE --images DIR) or a video (--video)"
            )
        if self.coco is not None and self.images is None:
            raise ValueError("adapt: --coco needs --images, the folder of the images it names")
        if self.epochs < 1 or self.refiner_epochs < 1:
            raise ValueError("adapt: give at least one epoch (--epochs, --refiner-epochs)")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"adapt: --val-fraction {self.val_fraction}: give a share in (0, 1)")
        if self.sim_per_site < 0:
            raise ValueError(f"adapt: --sim-per-site {self.sim_per_site}: give 0 or more")
        look_augmentation_from(self.look)  # names a bad field

    @property
    def base_pose_int8(self) -> Path:
        """The deployed 8-bit form of ``base_pose`` (beside it, as in ``weights/``)."""
        return Path(self.base_pose).with_name("rack_pose_int8.onnx")

    @property
    def look_augmentation(self) -> LookAugmentation:
        return look_augmentation_from(self.look)

    def record(self) -> dict:
        return json.loads(json.dumps(asdict(self)))


class AdaptRun:
    """One adaptation run in ``out``; :meth:`run` does the steps not yet done.

    ``progress(step_index, step_name)`` is called before each step (a progress bar)."""

    def __init__(self, plan: AdaptPlan, out: Path) -> None:
        self.plan, self.out = plan, Path(out)
        self.state_path = self.out / "adapt.json"
        self.state = {"plan": plan.record(), "done": {}}
        if self.state_path.is_file():
            old = json.loads(self.state_path.read_text(encoding="utf-8"))
            if old.get("plan") != plan.record():
                raise DetectorError(
                    "invalid_input",
                    f"{self.out} holds an adaptation run with other settings "
                    f"({self.state_path}): give the same command to resume it, or another --out",
                )
            self.state = old

    @property
    def models(self) -> Path:
        return self.out / "models"

    def done(self, step: str) -> bool:
        return step in self.state["done"]

    def run(self, progress: Callable[[int, str], None] | None = None) -> dict:
        """Do every step not yet done; returns the state ({"plan", "done": {step: result}})."""
        self.out.mkdir(parents=True, exist_ok=True)
        for k, step in enumerate(STEPS):
            if progress is not None:
                progress(k, step)
            if self.done(step):
                continue
            result = getattr(self, f"_{step}")()
            self.state["done"][step] = result
            self.state_path.write_text(json.dumps(self.state, indent=1), encoding="utf-8")
        return self.state

    # --- the steps ---------------------------------------------------------------------

    def _labels(self) -> tuple[Path, Path]:
        """(COCO file, its image folder): the hand labels, or the video's pseudo-labels."""
        if self.plan.video is None:
            return Path(self.plan.coco), Path(self.plan.images)
        return self.out / "pseudo" / "annotations.json", self.out / "pseudo"

    def _pseudo(self) -> dict:
        if self.plan.video is None:
            return {"used": False}
        from vibrack.detect.pseudo_labels import pseudo_label_video

        pseudo = self.out / "pseudo"
        if pseudo.exists():
            shutil.rmtree(pseudo)
        shipped_int8 = self.plan.base_pose_int8
        stages = tuple(map(Path, self.plan.base_stages))
        if not shipped_int8.is_file():
            raise DetectorError(
                "invalid_input",
                f"{shipped_int8}: the deployed pose model that labels the video is missing",
            )
        looks = self.plan.labelling_looks
        rep = pseudo_label_video(self.plan.video, pseudo, shipped_int8, stages,
                                 looks=None if looks is None else Path(looks))  # fmt: skip
        if rep["labelled"] == 0:
            raise DetectorError(
                "invalid_input",
                f"{self.plan.video}: no frame the solver is sure of ({rep['frames']} read; "
                + ", ".join(f"{k} {v}" for k, v in rep["skipped"].items())
                + "): give a longer video, or label frames by hand (--coco)",
            )
        return {"used": True, **rep}

    def _import(self) -> dict:
        from vibrack.datasets.importers import import_coco

        site = self.out / "site"
        if site.exists():
            shutil.rmtree(site)  # an import stopped half-way: start it again
        p = self.plan
        coco, images = self._labels()
        rep = import_coco(coco, images, site, p.val_fraction, p.seed)
        converted = _to_jpeg(site)
        counts = {s: len(list((site / "images" / s).glob("*.jpg"))) for s in SPLITS}
        if rep.imported == 0:
            raise DetectorError(
                "invalid_input",
                f"{coco}: no label imported ({len(rep.problems)} problems, listed in "
                f"{site / 'import_report.txt'}): fix the labels and run again",
            )
        if counts["val"] == 0 or counts["train"] == 0:
            raise DetectorError(
                "invalid_input",
                f"{coco}: {counts['train']} training and {counts['val']} validation frames "
                "after the split: label more frames or change --val-fraction",
            )
        return {
            "images": rep.images,
            "labels": rep.annotations,
            "imported": rep.imported,
            "problems": len(rep.problems),
            "converted_to_jpeg": converted,
            "train_frames": counts["train"],
            "val_frames": counts["val"],
        }

    def _data(self) -> dict:
        from vibrack.datasets.crops import make_crop_dataset

        data = self.out / "data"
        if data.exists():
            shutil.rmtree(data)
        for s in SPLITS:
            (data / "images" / s).mkdir(parents=True)
            (data / "labels" / s).mkdir(parents=True)
        site = self.out / "site"
        n_site = {s: _link_split(site, s, data, s, "site_") for s in SPLITS}
        n_sim = 0
        if self.plan.sim and self.plan.sim_per_site > 0:
            want = int(round(self.plan.sim_per_site * n_site["train"]))
            n_sim = _link_split(
                Path(self.plan.sim), "train", data, "train", "sim_", want, self.plan.seed
            )
        write_data_yaml(data)
        make_crop_dataset(data, self.out / "crops", size=self.plan.imgsz, seed=self.plan.seed)
        return {"site_train": n_site["train"], "site_val": n_site["val"], "sim_train": n_sim}

    def _pose(self) -> dict:
        from vibrack.detect.train import train_pose

        p = self.plan
        runs = self.out / "runs"
        last = runs / "pose" / "weights" / "last.pt"
        if last.is_file() and not (runs / "pose" / "weights" / "best.pt").is_file():
            run = train_pose(None, weights=last, resume=True)
        else:
            if not Path(p.base_pose).is_file():
                raise DetectorError(
                    "invalid_input", f"{p.base_pose}: no pose model to adapt (--base-pose)"
                )
            run = train_pose(
                self.out / "crops" / "data.yaml",
                weights=p.base_pose,
                project=runs,
                name="pose",
                look=p.look_augmentation,
                epochs=p.epochs,
                imgsz=p.imgsz,
                batch=p.batch,
                seed=p.seed,
            )
        return {"run": str(run), "best": str(run / "weights" / "best.pt")}

    def _refiner(self) -> dict:
        from vibrack.detect.refine_train import train_refiner
        from vibrack.detect.visibility_train import train_visibility

        p, data = self.plan, self.out / "data"
        self.models.mkdir(parents=True, exist_ok=True)
        reports = {}
        for stage, base, name in zip(
            ("coarse", "fine", "visibility"), p.base_stages, STAGE_FILES, strict=True
        ):
            common = dict(
                epochs=p.refiner_epochs, seed=p.seed, look=p.look_augmentation, init=Path(base)
            )
            if stage == "visibility":
                rep = train_visibility(data, self.models / name, lr=5e-4, **common)
            else:
                rep = train_refiner(data, self.models / name, stage=stage, lr=5e-4, **common)
            reports[stage] = rep
        return reports

    def _export(self) -> dict:
        from vibrack.detect.onnx_export import to_onnx

        best = Path(self.state["done"]["pose"]["best"])
        onnx_path = to_onnx(best, self.plan.export_imgsz)
        self.models.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(best, self.models / "rack_pose.pt")
        shutil.copyfile(onnx_path, self.models / "rack_pose.onnx")
        return {"onnx": str(self.models / "rack_pose.onnx")}

    def _quantize(self) -> dict:
        from vibrack.detect.quantize import quantize_pose_model

        res = quantize_pose_model(
            self.models / "rack_pose.onnx", self.out / "data", self.models / "rack_pose_int8.onnx"
        )
        return {"out": str(res["out"]), "calibration_inputs": res["calibration_inputs"]}

    def _evaluate(self) -> dict:
        from vibrack.detect.evaluate import evaluate_detector

        site = self.out / "site"
        stages = tuple(self.models / f for f in STAGE_FILES)
        shipped_int8 = self.plan.base_pose_int8
        candidates = {
            "adapted_int8": (self.models / "rack_pose_int8.onnx", stages),
            "adapted_float": (self.models / "rack_pose.onnx", stages),
        }
        if shipped_int8.is_file():
            candidates = {
                "shipped": (shipped_int8, tuple(map(Path, self.plan.base_stages))),
                **candidates,
            }
        scores = {}
        for name, (weights, refiner) in candidates.items():
            s = evaluate_detector(site, weights, quiet=True, track=True, refiner=refiner)
            scores[name] = {
                k: s[k] for k in ("ap50", "ap50_95", "ar", "kpt_err_px", "latency_ms", "images")
            }
        f, q = scores["adapted_float"], scores["adapted_int8"]
        int8_ok = q["ap50"] >= f["ap50"] - 0.01 and _le(
            q["kpt_err_px"], INT8_TOLERANCE * f["kpt_err_px"]
        )
        default = "rack_pose_int8.onnx" if int8_ok else "rack_pose.onnx"
        return {"scores": scores, "default_pose": str(self.models / default)}

    def _card(self) -> dict:
        from vibrack.detect.adapt_card import write_card

        path = write_card(self.state, self.models / "MODEL_CARD.md")
        return {"card": str(path)}


def _le(a: float, b: float) -> bool:
    """a <= b, with NaN (no keypoint matched) as the worst."""
    return bool(np.isfinite(a) and (not np.isfinite(b) or a <= b))


def _to_jpeg(root: Path) -> int:
    """Rewrite every non-JPEG image under ``root/images`` as JPEG (quality 95; every
    reader of a data set takes ``*.jpg``); returns how many were converted.

    Raises:
        DetectorError: an image OpenCV cannot read (named)."""
    n = 0
    for path in sorted((root / "images").glob("*/*")):
        if path.suffix.lower() == ".jpg" or path.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        image = cv2.imread(str(path))
        if image is None:
            raise DetectorError(
                "invalid_input", f"{path}: unreadable image: re-export it as JPEG or PNG"
            )
        cv2.imwrite(str(path.with_suffix(".jpg")), image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        path.unlink()
        n += 1
    return n


def _link_split(
    src: Path,
    split: str,
    dst: Path,
    dst_split: str,
    prefix: str,
    most: int | None = None,
    seed: int = 0,
) -> int:
    """Hard-link (or copy) the labelled frames of ``src``'s ``split`` into ``dst``'s
    ``dst_split``, names prefixed (site and simulated frames never collide, and each
    keeps its own sequence for the tracker); ``most``: a random subset that large.
    Returns how many frames."""
    images = [
        p
        for p in sorted((src / "images" / split).glob("*.jpg"))
        if (src / "labels" / split / f"{p.stem}.txt").is_file()
    ]
    if most is not None and most < len(images):
        pick = np.sort(np.random.default_rng(seed).choice(len(images), most, replace=False))
        images = [images[i] for i in pick]
    for image in images:
        label = src / "labels" / split / f"{image.stem}.txt"
        for a, b in (
            (image, dst / "images" / dst_split / f"{prefix}{image.name}"),
            (label, dst / "labels" / dst_split / f"{prefix}{label.name}"),
        ):
            try:
                b.hardlink_to(a)
            except OSError:
                shutil.copyfile(a, b)
    return len(images)
