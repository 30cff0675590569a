"""A simulated machine driven by an operator, as in the paper's UGUI panel: send the
rack to a target point and angle, start a single vibration cycle there.

:class:`OperatedTrajectory` replaces an episode's planned trajectory: it holds the
current pose until a command comes, then appends that command's segments (built by
the same :class:`~vibrack.sim.controller.CycleTrajectory` as the planned cycles, so
the motion, the vertical insertion and the PID are the same) starting at the
command's time.  Points are rack centres in the machine frame (metres, x forward
along the arm at zero swing, y to the left), angles the rack angle θ (degrees).
"""

from __future__ import annotations

import numpy as np

from vibrack.errors import VibrackError
from vibrack.sim.controller import CycleTrajectory, InsertionPoint, Segment
from vibrack.sim.episode import Episode
from vibrack.sim.kinematics import Unreachable


class CommandRejected(VibrackError):
    """An operator command the machine cannot carry out (out of reach)."""


class OperatedTrajectory:
    """Joint references (5,) radians over time from operator commands."""

    def __init__(self, episode: Episode, t_now_s: float):
        self.scenario = episode.scenario
        _, q = episode.trajectory.at(t_now_s)
        self.segments: list[Segment] = [Segment("idle", -1, 0.0, t_now_s, lambda s, q=q: q)]
        self.end_s = t_now_s
        self.count = 0
        # start above the episode's first planned point, ready for a cycle
        first = episode.planned_points[0]
        self.point = first
        self.goto(t_now_s, *first.centre_xy_m, first.rack_angle_deg)

    def _append(self, t_s: float, point: InsertionPoint, phases: tuple[str, ...]) -> float:
        # commands queue: one given while the machine is busy starts when it is done
        t_s = max(t_s, self.end_s)
        q_now = self.at(t_s)[1]
        try:
            plan = CycleTrajectory(self.scenario, [point], q_now)
        except Unreachable:
            raise CommandRejected(
                "unreachable",
                f"({point.centre_xy_m[0]:.1f}, {point.centre_xy_m[1]:.1f}) m "
                "at that angle is out of the arm's reach",
            ) from None
        self.count += 1
        start = t_s
        for seg in plan.segments:
            if seg.phase in phases:
                self.segments.append(
                    Segment(seg.phase, self.count, start, seg.duration_s, seg.joints)
                )
                start += seg.duration_s
        self.end_s = start
        self.point = point
        return start

    def goto(self, t_s: float, x_m: float, y_m: float, angle_deg: float) -> float:
        """Move the rack above (x, y) at travel height, turned to ``angle_deg`` (after
        what is queued); returns the time it will be there."""
        p = InsertionPoint(self.count, (float(x_m), float(y_m)), float(angle_deg), 0.0)
        return self._append(t_s, p, ("move", "stop"))

    def cycle(self, t_s: float, dwell_s: float) -> float:
        """One vibration cycle where the rack is: insert, vibrate ``dwell_s``, pull out."""
        p = InsertionPoint(self.count, self.point.centre_xy_m, self.point.rack_angle_deg, dwell_s)
        return self._append(t_s, p, ("insert", "vibrate", "pull_out"))

    def at(self, t_s: float) -> tuple[Segment, np.ndarray]:
        for seg in reversed(self.segments):
            if t_s >= seg.start_s:
                s = (t_s - seg.start_s) / seg.duration_s if seg.duration_s > 0 else 1.0
                if s <= 1.0:
                    return seg, seg.joints(min(max(s, 0.0), 1.0))
                last = seg.joints(1.0)
                return Segment("idle", seg.insertion, seg.start_s, 0.0, lambda s, q=last: q), last
        seg = self.segments[0]
        return seg, seg.joints(0.0)


def operate(episode: Episode, t_now_s: float = 0.0) -> OperatedTrajectory:
    """Put ``episode`` under operator control from ``t_now_s`` on."""
    traj = OperatedTrajectory(episode, t_now_s)
    episode.trajectory = traj
    return traj
