"""Simulator throughput: labelled 640 x 640 frames per second (render RGB + depth,
labels, JPEG, YOLO/COCO/ground-truth files), headless on the CPU, with the plain look
and with the randomised one (paints, lights, distractors, lens warp, camera effects;
three episodes, so each episode's set-up is counted).

    python benchmarks/bench_sim.py [--frames 120] [--photos DIR]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from vibrack.sim.dataset import simulate  # noqa: E402
from vibrack.sim.episode import Episode  # noqa: E402
from vibrack.sim.scenario import Scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--photos", help="real photographs for the randomised look's backgrounds")
    args = ap.parse_args()
    sc = Scenario(seed=2024, frames=args.frames)
    ep = Episode(sc, render=False)
    t0 = time.perf_counter()
    for _ in ep.frames(args.frames):
        pass
    physics = (time.perf_counter() - t0) / args.frames
    with tempfile.TemporaryDirectory() as tmp:
        summary = simulate(sc, tmp, quiet=True)
    look = {"preset": "randomised", **({"photos_dir": args.photos} if args.photos else {})}
    randomised = sc.model_copy(update={"frames": args.frames // 3, "sequences": 3})
    randomised = Scenario.model_validate({**randomised.model_dump(mode="json"), "look": look})
    with tempfile.TemporaryDirectory() as tmp:
        looked = simulate(randomised, tmp, quiet=True)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, MuJoCo {mujoco.__version__}, "
        f"MUJOCO_GL={os.environ['MUJOCO_GL']}, numpy {np.__version__}\n"
    )
    print("| stage | per frame ms | frames/s |")
    print("|---|---|---|")
    print(
        f"| physics + PID + sensors + labels (no render), 0.5 s of simulated time | {1e3 * physics:.1f} | {1 / physics:.1f} |"
    )
    print(
        f"| full labelled frame, 640 x 640 (render RGB + depth, labels, JPEG, files) | {1e3 / summary['fps']:.1f} | {summary['fps']:.1f} |"
    )
    what = "with photos" if args.photos else "no photos"
    print(
        f"| the same, randomised look ({what}; 3 episodes, set-up included) | {1e3 / looked['fps']:.1f} | {looked['fps']:.1f} |"
    )


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_sim"):
        main()
