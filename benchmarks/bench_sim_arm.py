"""The arm's inclinometers on the simulator: the pipeline on the simulator's exact
keypoints with Gaussian noise added, each frame with and without the mount's reach and
height from the simulated boom and stick inclinometers (``terminal.rods
.mount_pin_in_arm_plane`` on the simulator's noisy sensor readings, as the terminal
passes them), on the same frames and the same noise.

    python benchmarks/bench_sim_arm.py [--seeds 51 52 53] [--frames 160] [--noise 2 3]

The simulator's machine, sensors and their noise are its own (``vibrack.sim``), so this
checks the conventions (the mount frame's a and b against the arm's reach and height)
and the gain on data the generator did not make.  Live answers, no placement given.
"""

from __future__ import annotations

import argparse

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.pipeline import AnglePipeline, oracle_keypoints
from vibrack.pipeline.sources import SimulatorSource
from vibrack.sim.scenario import Scenario
from vibrack.terminal.rods import MachineGeometry, mount_pin_in_arm_plane


def run(frames: list, noise_px: float, use_arm: bool, geom: MachineGeometry) -> dict:
    """mean, max (deg), refusals (%) and the worst frame (index, stated σ deg) of one
    pass over the frames."""
    rng = np.random.default_rng(5)  # the same keypoint noise with and without the arm

    def noisy(frame):
        kp, box, n, mode = oracle_keypoints(frame)
        if kp is not None:
            kp = kp.copy()
            kp[:, :2] += rng.normal(0.0, noise_px, (len(kp), 2))
        return kp, box, n, mode

    pipe = AnglePipeline(noisy, sequence="cab")
    errors, stds, where, refused = [], [], [], 0
    for k, fr in enumerate(frames):
        sensors = fr.meta["sim"].sensors
        fr.meta.pop("arm_m", None)
        if use_arm:
            fr.meta["arm_m"] = mount_pin_in_arm_plane(
                geom, sensors.inclinometer_boom_deg, sensors.inclinometer_stick_deg
            )
        est = pipe.process(fr)
        if est.result.ok:
            errors.append(abs(rack_angle_error_deg(est.result.angle_deg, fr.meta["sim"].angle_deg)))
            stds.append(est.result.angle_std_deg)
            where.append(k)
        else:
            refused += 1
    e = np.array(errors)
    worst = int(np.argmax(e))
    return {
        "mean": float(e.mean()),
        "max": float(e.max()),
        "refused": 100.0 * refused / len(frames),
        "worst": f"{where[worst]} (σ {stds[worst]:.1f})",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[51, 52, 53])
    ap.add_argument("--frames", type=int, default=160)
    ap.add_argument("--noise", type=float, nargs="+", default=[2.0, 3.0])
    a = ap.parse_args()
    geom = MachineGeometry()
    print(
        "| seed | keypoint noise | mean °, without / with the arm | max ° | refused % | worst frame |"
    )
    print("|---|---|---|---|---|---|")
    for seed in a.seeds:
        sc = Scenario(seed=seed, fps=2.0, frames=a.frames, camera={"width": 640, "height": 640},
                      distractors={"people": 0, "machines": 0, "buckets": 0})  # fmt: skip
        frames = list(SimulatorSource(sc))
        for noise in a.noise:
            off, on = run(frames, noise, False, geom), run(frames, noise, True, geom)
            print(f"| {seed} | {noise:.0f} px | {off['mean']:.2f} / {on['mean']:.2f} "
                  f"| {off['max']:.1f} / {on['max']:.1f} | {off['refused']:.1f} / {on['refused']:.1f} "
                  f"| {off['worst']} / {on['worst']} |",
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_sim_arm"):
        main()
