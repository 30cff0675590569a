"""Cost of a Cycles frame (``sim.cycles``) against its samples, on this machine's CPU,
beside the MuJoCo frame of the same state; and how far each sample count is from the
reference (256 samples) in mean absolute difference of 8-bit values.

    python benchmarks/bench_cycles.py [--size 640] [--samples 4,16,64]

Needs ``pip install bpy==5.0.1 --no-deps``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from vibrack.sim.episode import Episode
from vibrack.sim.scenario import Scenario

REFERENCE_SAMPLES = 256


def frame(size: int, renderer: str, samples: int):
    sc = Scenario.model_validate(
        {"seed": 2024, "frames": 2, "camera": {"width": size, "height": size},
         "renderer": renderer, "cycles_samples": samples}
    )  # fmt: skip
    e = Episode(sc, 0)
    try:
        if e.cycles is not None:  # the first frame pays Blender's start (BVH, kernels)
            e.cycles.scene.cycles.samples = 1
        list(e.frames(1))
        if e.cycles is not None:
            e.cycles.scene.cycles.samples = samples
        t0 = time.perf_counter()
        fr = next(e.frames(1, start_s=0.5))
        return fr.image, time.perf_counter() - t0
    finally:
        e.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=640)
    ap.add_argument("--samples", default="4,16,64")
    a = ap.parse_args()
    _, mj_s = frame(a.size, "mujoco", 1)
    ref, ref_s = frame(a.size, "cycles", REFERENCE_SAMPLES)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores; {a.size} x {a.size} px, denoised (OpenImageDenoise)\n"
    )
    print("| renderer | samples | s a frame | mean abs. difference to 256 samples (8-bit) |")
    print("|---|---|---|---|")
    print(f"| MuJoCo | – | {mj_s:.2f} | – |")
    for n in [int(s) for s in a.samples.split(",")]:
        img, s = frame(a.size, "cycles", n)
        diff = np.abs(img.astype(int) - ref.astype(int)).mean()
        print(f"| Cycles | {n} | {s:.2f} | {diff:.2f} |")
    print(f"| Cycles | {REFERENCE_SAMPLES} | {ref_s:.2f} | 0 |")


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_cycles"):
        main()
