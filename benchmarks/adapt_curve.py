"""The site-adaptation curve: error on a look no training saw, against labelled frames N.

The held-out look: the randomised look (or, ``--look plain``, the plain one) with the
rack painted purple, a paint no preset draws (``sim.scenario.HELD_OUT_PAINTS``), so no
training frame of the shipped models shows it.  A pool of its frames stands in for a site's labelled frames (the simulator's
own COCO file, what CVAT would export); for each N, ``vibrack adapt`` runs on N of them
(spread over the pool, 80 % trained on) mixed with as many simulated frames of the
shipped training data (``--sim``), and the adapted detector is scored end to end on
test episodes of the same look (other seeds), as the look benchmark scores a condition.
Row N = 0 is the shipped detector; "clean" is the shipped detector on the plain look,
the reference the 50-frame point is held to (within 1.5x); "0, with the all-looks
detector" the pipeline's default (``pipeline.detector_choice``).  ``--video`` adds the
row of pseudo-labels from an unlabelled clip of the look (``vibrack adapt --video``,
which labels it with the shipped and the all-looks detector chosen per camera).  ``--ns
""`` leaves the labelled rows out.

    python benchmarks/adapt_curve.py --sim DATA --work DIR [--ns 25,50,100,200]
        [--epochs 8] [--refiner-epochs 3] [--video] [--plot docs/images/adapt_curve.png]

Writes the table (stdout, ``benchmarks/results/adapt_curve.json``) and the plot.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("YOLO_OFFLINE", "1")

#: seeds of the held-out look: its labelled pool, its test episodes, its unlabelled clip
POOL_SEED, TEST_SEED, CLIP_SEED, CLEAN_SEED = 2300, 2400, 2500, 2401
#: the held-out paint, on the randomised look (light, fog, lens, field of view drawn per
#: camera) or on the plain one (a single change from the shipped models' training look)
LOOKS = {
    "randomised": {"preset": "randomised", "rack_paints": ["purple"]},
    "plain": {"preset": "plain", "rack_paints": ["purple"]},
}


def scenario(seed: int, frames: int, sequences: int, fps: float, look: dict, **kw):
    from vibrack.sim.scenario import Scenario

    return Scenario(seed=seed, frames=frames, sequences=sequences, fps=fps, look=look, **kw)


def subset_coco(pool: Path, n: int, out: Path) -> Path:
    """A COCO file of ``n`` of the pool's frames, evenly spread (every camera in it)."""
    doc = json.loads((pool / "annotations.json").read_text())
    pick = set(np.linspace(0, len(doc["images"]) - 1, n).round().astype(int).tolist())
    images = [im for k, im in enumerate(doc["images"]) if k in pick]
    ids = {im["id"] for im in images}
    sub = {
        **doc,
        "images": images,
        "annotations": [a for a in doc["annotations"] if a["image_id"] in ids],
    }
    out.write_text(json.dumps(sub))
    return out


def score(weights: Path, stages, sc, runs: int, looks: Path | None = None) -> dict:
    """The look benchmark's row (AP50, px, angle, refusals) of a detector on ``sc``
    (with ``looks``, the all-looks detector chosen beside it per camera)."""
    from vibrack.evaluate.looks import record_frame, score_condition
    from vibrack.evaluate.run import evaluate_runs
    from vibrack.pipeline.detector_choice import site_keypoints
    from vibrack.sim.model import installed_camera_placement

    kept: list[dict] = []
    kp = site_keypoints(weights, tuple(stages), looks)
    evaluate_runs(sc, runs, kp, placement=installed_camera_placement(sc),
                  on_frame=lambda f, k, b, s: kept.append(record_frame(f, k, b, s)))  # fmt: skip
    return score_condition(kept)


def adapt(work: Path, name: str, *source: str, sim: Path, epochs: int, refiner_epochs: int):
    """``vibrack adapt`` in its own process (MuJoCo's EGL context, made here to render,
    and torch's CUDA bindings do not share one); (pose model, stages, run state)."""
    import subprocess

    from vibrack.detect.adapt import STAGE_FILES

    out = work / name
    cmd = [sys.executable, "-m", "vibrack.cli", "adapt", *source, "--out", str(out), "--sim", str(sim),
           "--epochs", str(epochs), "--refiner-epochs", str(refiner_epochs)]  # fmt: skip
    print(f"  {name}: {' '.join(cmd[3:])}", flush=True)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(
            proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"
        )
    state = json.loads((out / "adapt.json").read_text())
    pose = Path(state["done"]["evaluate"]["default_pose"])
    return pose, tuple(out / "models" / f for f in STAGE_FILES), state


def row(label: str, n, s: dict) -> str:
    def f(v, d=2):
        return "–" if v is None else f"{v:.{d}f}"

    return (f"| {label} | {n} | {f(s['ap50'])} | {f(s['kpt_err_px'])} | {f(s['angle_mean_deg'])} | "
            f"{f(s['angle_max_deg'], 1)} | {f(s['refused_in_sight_pct'], 1)} | {f(s['far_off_pct'], 1)} |")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", type=Path, required=True, help="simulated training frames to mix in")
    ap.add_argument("--work", type=Path, required=True, help="folder for the pool and the runs")
    ap.add_argument("--ns", default="25,50,100,200")
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--refiner-epochs", type=int, default=3)
    ap.add_argument("--test-runs", type=int, default=3, help="test episodes")
    ap.add_argument("--test-frames", type=int, default=40, help="frames per test episode")
    ap.add_argument("--video", action="store_true", help="also the pseudo-label row")
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument("--look", choices=sorted(LOOKS), default="randomised",
                    help="the preset the purple rack is drawn on")  # fmt: skip
    a = ap.parse_args()
    look = LOOKS[a.look]
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS, LOOKS_DIR
    from vibrack.sim.dataset import simulate

    ns = [int(n) for n in a.ns.split(",") if n.strip()]  # "": the N = 0 rows alone
    a.work.mkdir(parents=True, exist_ok=True)
    pool = a.work / "pool"
    if ns and not (pool / "annotations.json").is_file():
        simulate(scenario(POOL_SEED, 20, -(-max(ns) // 20), 0.5, look), pool, quiet=True)
    test = scenario(TEST_SEED, a.test_frames, 1, 2.0, look)
    common = dict(sim=a.sim.resolve(), epochs=a.epochs, refiner_epochs=a.refiner_epochs)
    results = {
        "clean": score(
            DEFAULT_WEIGHTS,
            DEFAULT_REFINER,
            scenario(CLEAN_SEED, a.test_frames, 1, 2.0, {}),
            a.test_runs,
        )
    }
    results["0"] = score(DEFAULT_WEIGHTS, DEFAULT_REFINER, test, a.test_runs)
    # the pipeline's default: the all-looks detector chosen beside the shipped one
    results["0_pair"] = score(DEFAULT_WEIGHTS, DEFAULT_REFINER, test, a.test_runs, LOOKS_DIR)
    for n in ns:
        coco = subset_coco(pool, n, a.work / f"labels_{n}.json")
        pose, stages, _ = adapt(
            a.work, f"adapt_{n}", "--coco", str(coco), "--images", str(pool), **common
        )
        results[str(n)] = score(pose, stages, test, a.test_runs)
        print(row("adapted", n, results[str(n)]), flush=True)  # kept if a later step fails
    if a.video:
        clip = a.work / "clip"
        if not (clip / "data.yaml").is_file():
            simulate(scenario(CLIP_SEED, 120, 1, 2.0, look, val_fraction=0.0), clip, quiet=True)
        try:
            pose, stages, state = adapt(
                a.work, "adapt_video", "--video", str(clip / "images" / "train"), **common
            )
            results["video"] = {
                **score(pose, stages, test, a.test_runs),
                "pseudo": state["done"]["pseudo"],
            }
            results["video_pair"] = score(pose, stages, test, a.test_runs, LOOKS_DIR)
        except RuntimeError as err:  # too few sure frames: the table says so
            state = a.work / "adapt_video" / "adapt.json"
            done = json.loads(state.read_text())["done"] if state.is_file() else {}
            results["video_failed"] = {"error": str(err), "pseudo": done.get("pseudo")}
    print(f"held-out look: {a.look}, rack paint purple (never drawn); test: {a.test_runs} episodes of {a.test_frames} "
          f"frames (seed {TEST_SEED}); adapt: {a.epochs} pose epochs, {a.refiner_epochs} per patch stage\n")  # fmt: skip
    print(
        "| detector | labelled frames N | AP50 | keypoint px | angle mean ° | angle max ° | refused in sight % | > 10° off % |"
    )
    print("|---|---|---|---|---|---|---|---|")
    print(row("shipped, plain look (clean)", "–", results["clean"]))
    print(row("shipped", 0, results["0"]))
    print(row("shipped with the all-looks detector, chosen per camera", 0, results["0_pair"]))
    for n in ns:
        print(row("adapted", n, results[str(n)]))
    if "video" in results:
        p = results["video"]["pseudo"]
        print(
            row(
                f"adapted, pseudo-labels of a 60 s clip ({p['labelled']} frames)",
                0,
                results["video"],
            )
        )
        print(
            row("the same with the all-looks detector, chosen per camera", 0, results["video_pair"])
        )
    if "video_failed" in results:
        v = results["video_failed"]
        print(
            f"\npseudo-labels of a 60 s clip of the look: {v['pseudo']}; adapt stopped: {v['error']}"
        )
    (a.work / "curve.json").write_text(json.dumps(results, indent=1, default=str))
    if a.plot is not None:
        plot(results, ns, a.plot)


def plot(results: dict, ns: list[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, key, label in ((axes[0], "kpt_err_px", "keypoint error, px"),
                           (axes[1], "angle_mean_deg", "angle mean error, °")):  # fmt: skip
        xs = [0, *ns]
        ys = [results[str(n)][key] for n in xs]
        ax.plot(xs, [np.nan if y is None else y for y in ys], "o-", label="adapted (0: shipped)")
        clean = results["clean"][key]
        if clean is not None:
            ax.axhline(clean, color="grey", ls="--", label="shipped, plain look")
            ax.axhline(1.5 * clean, color="grey", ls=":", label="1.5 x plain look")
        if "video" in results and results["video"][key] is not None:
            ax.plot([0], [results["video"][key]], "s", color="C2", label="pseudo-labels only")
        ax.set_xlabel("labelled frames of the held-out look, N")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    from results import recorded

    # each look its own results file: read --look before main() parses the rest
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--look", default="randomised")
    look_name = pre.parse_known_args()[0].look
    with recorded("adapt_curve" if look_name == "randomised" else f"adapt_curve_{look_name}"):
        main()
