"""The vibration cycle: a block plan, joint trajectories, and PID joint control.

Plan (Ren et al. 2024, Fig. 10): for each insertion point the rack is aligned above
the point and turned to its angle (``move``), settles (``stop``), is lowered
vertically until the rods reach into the previous lift (``insert``), held while the
rods vibrate (``vibrate``), raised vertically (``pull_out``), and the machine goes on
to the next point.  Points are laid strip by strip over the block with neighbouring
insertions at most ``spacing_factor`` x R apart (DOMAIN.md: <= 1.5 R).

Control: one PID per joint on motor torques, computed-torque style: torque = bias
forces (gravity, Coriolis: MuJoCo's ``qfrc_bias``) + mass matrix x (PD acceleration on
the tracking error + an integral term for what the model leaves out, e.g. damping).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from vibrack.sim.kinematics import JOINTS, Arm, Unreachable, pin_height_for_tip
from vibrack.sim.scenario import Scenario

PHASES = ("move", "stop", "insert", "vibrate", "pull_out")
ACTUATORS = ("swing_motor", "boom_motor", "stick_motor", "mount_motor", "rotator_motor")
STOP_S = 1.5


@dataclass(frozen=True)
class InsertionPoint:
    """Where and how one insertion goes: rack centre (machine frame, m), rack angle
    (deg), dwell (s)."""

    index: int
    centre_xy_m: tuple[float, float]
    rack_angle_deg: float
    dwell_s: float


def plan_block(scenario: Scenario, rng: np.random.Generator) -> list[InsertionPoint]:
    """Insertion points strip by strip across the worked band (serpentine).

    With the rows across the arm (theta near 0) the six rods of a 2 x 3 rack cover
    L x W; neighbouring insertions are spaced so that the gap between the nearest rods
    of two insertions is at most spacing_factor * R.  With ``random_angles`` the angle
    of each point is drawn in the rotator range, 5 degrees off its end stops, or in
    ``random_angle_range_deg`` (training data); otherwise it keeps the rows parallel to
    the block's long side.
    """
    b, v = scenario.block, scenario.vibration
    dims = scenario.rack.dims()
    gap = v.spacing_factor * v.radius_m
    step_along = dims.length_m + gap  # lateral, along the rows
    step_across = dims.width_m + gap  # radial, across the rows
    xs = np.arange(b.near_m, b.far_m + 1e-9, step_across)
    ys = np.arange(-b.half_width_m, b.half_width_m + 1e-9, step_along)
    lo, hi = scenario.machine.rotator_range_deg
    lo, hi = lo + 5.0, hi - 5.0  # insertions stay off the rotator's end stops
    if v.random_angle_range_deg is not None:
        lo, hi = max(lo, v.random_angle_range_deg[0]), min(hi, v.random_angle_range_deg[1])
    if v.random_angles and not lo < hi:
        raise ValueError(
            f"vibration random_angle_range_deg {v.random_angle_range_deg} leaves no angle "
            f"inside the rotator range {scenario.machine.rotator_range_deg} (5 deg off its stops)"
        )
    points = []
    for i, x in enumerate(xs):
        for y in ys if i % 2 == 0 else ys[::-1]:
            if v.random_angles:
                angle = float(rng.uniform(lo, hi))
            else:
                angle = float(np.rad2deg(-np.arctan2(y, x)))  # rows stay along the block's y
            dwell = float(rng.uniform(*v.dwell_s))
            points.append(InsertionPoint(len(points), (float(x), float(y)), angle, dwell))
    return points


@dataclass
class Segment:
    """A piece of trajectory: joints q(s) (5,) radians for s in [0, 1] over ``duration_s``."""

    phase: str
    insertion: int
    start_s: float
    duration_s: float
    joints: Callable[[float], np.ndarray]


class CycleTrajectory:
    """Joint references over time for a list of insertion points."""

    def __init__(self, scenario: Scenario, points: list[InsertionPoint], q_home: np.ndarray):
        self.arm = Arm(scenario.machine.boom_m, scenario.machine.stick_m)
        dims = scenario.rack.dims()
        b, v, mach = scenario.block, scenario.vibration, scenario.machine
        travel_pin = pin_height_for_tip(
            b.layer_m + v.travel_clearance_m, dims.height_m, dims.rod_length_m
        )
        deep_pin = pin_height_for_tip(-v.depth_into_previous_m, dims.height_m, dims.rod_length_m)
        self.segments: list[Segment] = []
        t, q_prev = 0.0, np.asarray(q_home, float)
        speed = np.deg2rad(mach.max_joint_speed_deg_s)
        for p in points:
            try:
                q_top = self.arm.solve(np.array([*p.centre_xy_m, travel_pin]), p.rack_angle_deg)
                self.arm.solve(np.array([*p.centre_xy_m, deep_pin]), p.rack_angle_deg)
            except Unreachable:
                continue  # the planner's band is reachable by default; a custom one may not be
            move_s = max(2.0, float(np.max(np.abs(q_top - q_prev))) / speed * 1.5)
            vertical_s = (travel_pin - deep_pin) / mach.vertical_speed_m_s
            self._add("move", p.index, t, move_s, _smooth_joint_path(q_prev, q_top))
            t += move_s
            self._add("stop", p.index, t, STOP_S, lambda s, q=q_top: q)
            t += STOP_S
            self._add("insert", p.index, t, vertical_s, self._vertical(p, travel_pin, deep_pin))
            t += vertical_s
            q_deep = self.arm.solve(np.array([*p.centre_xy_m, deep_pin]), p.rack_angle_deg)
            self._add("vibrate", p.index, t, p.dwell_s, lambda s, q=q_deep: q)
            t += p.dwell_s
            self._add("pull_out", p.index, t, vertical_s, self._vertical(p, deep_pin, travel_pin))
            t += vertical_s
            q_prev = q_top
        if not self.segments:
            raise Unreachable("unreachable", "no insertion point of the plan is within reach")
        self.end_s = t

    def _add(self, phase, insertion, start, duration, fn) -> None:
        self.segments.append(Segment(phase, insertion, start, duration, fn))

    def _vertical(self, p: InsertionPoint, z_from: float, z_to: float):
        def joints(s: float) -> np.ndarray:
            w = 0.5 - 0.5 * np.cos(np.pi * s)
            z = z_from + w * (z_to - z_from)
            return self.arm.solve(np.array([*p.centre_xy_m, z]), p.rack_angle_deg)

        return joints

    def at(self, t_s: float) -> tuple[Segment, np.ndarray]:
        """(segment, joint reference (5,)) at time t; past the end, the last pose."""
        t_s = min(max(t_s, 0.0), self.end_s)
        for seg in self.segments:
            if t_s <= seg.start_s + seg.duration_s:
                s = (t_s - seg.start_s) / seg.duration_s if seg.duration_s > 0 else 1.0
                return seg, seg.joints(min(max(s, 0.0), 1.0))
        seg = self.segments[-1]
        return seg, seg.joints(1.0)


def _smooth_joint_path(q0: np.ndarray, q1: np.ndarray):
    def joints(s: float) -> np.ndarray:
        w = 0.5 - 0.5 * np.cos(np.pi * s)  # zero speed at both ends
        return q0 + w * (q1 - q0)

    return joints


class JointPID:
    """Computed-torque PID on the machine's five joints.

    Args:
        model: the MuJoCo model (joints named as in ``kinematics.JOINTS``).
        natural_hz: bandwidth of the PD part (critically damped).
        integral_per_s: integral gain relative to the proportional one.
    """

    def __init__(self, model: mujoco.MjModel, natural_hz: float = 2.5, integral_per_s: float = 1.0):
        self.qadr = np.array([model.joint(n).qposadr[0] for n in JOINTS])
        self.dadr = np.array([model.joint(n).dofadr[0] for n in JOINTS])
        self.act = np.array([model.actuator(n).id for n in ACTUATORS])
        w = 2 * np.pi * natural_hz
        self.kp, self.kd, self.ki = w * w, 2 * w, w * w * integral_per_s
        self.integral = np.zeros(len(JOINTS))

    def joints(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self.qadr].copy()

    def set_joints(self, data: mujoco.MjData, q: np.ndarray) -> None:
        data.qpos[self.qadr] = q
        data.qvel[self.dadr] = 0.0

    def control(self, model, data, q_ref: np.ndarray, qd_ref: np.ndarray, dt: float) -> None:
        """Write motor torques tracking (q_ref, qd_ref)."""
        e = q_ref - data.qpos[self.qadr]
        ed = qd_ref - data.qvel[self.dadr]
        self.integral = np.clip(self.integral + e * dt, -0.05, 0.05)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        accel = np.zeros(model.nv)
        accel[self.dadr] = self.kp * e + self.kd * ed + self.ki * self.integral
        data.ctrl[self.act] = (data.qfrc_bias + M @ accel)[self.dadr]
