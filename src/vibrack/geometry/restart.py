"""Restarting a sequence's camera estimate from the best of several candidate states.

Early in a sequence the fused camera may sit in a wrong local minimum found from one
frame.  On the restart schedule (``sequence.RESTART_AT``) the solver compares the
current state, that state with the mount axis turned about the vertical (the heading
is the least determined part early on), and the best frames' own single-frame fits,
scoring each by the robust cost of a few buffered frames (plus the installed camera
placement's prior on the arm-plane offset, when there is one), and relinearises from
the winner.  A mixin of :class:`~vibrack.geometry.sequence.SequenceSolver` (it uses its
state: ``R_b0``, ``s``, ``info``, ``lin``, the priors and the frame buffer).
"""

from __future__ import annotations

import numpy as np

from vibrack.geometry.level_batch import LevelStart, level_costs
from vibrack.geometry.robust_method import fit_rack_vanishing_points, translation_given_rotation
from vibrack.rack import rot_z

#: frames whose own single-frame fits are kept as restart candidates
RESTART_WINDOW = 32
RESTART_CANDIDATES = 3
#: turns of the mount-axis heading tried as restart candidates (deg)
HEADING_TURNS_DEG = (-45.0, -20.0, -8.0, 8.0, 20.0, 45.0)
#: buffered frames used to score a restart candidate
SCORE_FRAMES = 8


class RestartCandidates:
    """Candidate states for a restart, and saving / restoring the solver's state."""

    def _restart_from_best(self) -> None:
        """Pick the best starting state among the current one, the current one turned
        about ``u`` (the mount-axis heading is the least determined part early on),
        and the best frames' own fits; relinearise from it.

        Candidates are scored by the cost of a few buffered frames fitted at each (no
        relinearisation), so a wrong local minimum found from one early frame does
        not steer the camera for the rest of the sequence.  The fits run in batches
        (``level_batch``): the current state and its turns at once, then the frames'
        own fits (``_best_free_state``).  The winner is the one full scores in
        candidate order pick (tests/geometry/test_level_batch.py); one fit at a time,
        a restart cost ~60 ms.
        """
        frees = sorted((b[2] for b in self.buffer if b[2] is not None), key=lambda f: f.rms_px)[
            :RESTART_CANDIDATES
        ]
        probe = self.buffer[:: max(1, len(self.buffer) // SCORE_FRAMES)][:SCORE_FRAMES]
        saved = self._snapshot()
        # the current state and its turns: each probe frame from its buffered fit
        warm = [(saved, self._placement_cost(), self._probe_starts(probe, -0.0))]
        for turn in HEADING_TURNS_DEG:
            self._restore(saved)
            self._turn_mount(turn)
            warm.append(
                (self._snapshot(), self._placement_cost(), self._probe_starts(probe, -turn))
            )
        frame_costs = self._best_start_costs([starts for _, _, frames in warm for starts in frames])
        best, best_cost = None, float("inf")
        current_costs = frame_costs[: len(probe)]
        for k, (state, prior, _) in enumerate(warm):
            costs = frame_costs[k * len(probe) : (k + 1) * len(probe)]
            cost = prior
            for c in costs:  # summed in the frames' own order
                cost += c
            if best is None or cost < best_cost:
                best, best_cost = state, cost
        if frees:
            best = self._best_free_state(frees, probe, saved, current_costs, best, best_cost)
        self._restore(best)
        self._relinearise()

    def _best_free_state(self, frees, probe, saved, current_costs, best, best_cost):
        """The best of ``best`` (cost ``best_cost``) and the states restarted from the
        frames' own fits ``frees``, scored on ``probe``: first on the frame the current
        state fits worst (``current_costs``), which rules out a candidate whose cost
        there already reaches ``best_cost`` (every frame's cost is >= 0; its start-up
        fits are the costly part), then the candidates left on the other frames, all in
        one batch."""
        states = []
        for free in frees:
            self._restore(saved)
            self._set_state(free)
            states.append((self._snapshot(), self._placement_cost()))
        worst = int(np.argmax(current_costs))  # the first of equals, as a stable sort
        rounds = ([worst], [j for j in range(len(probe)) if j != worst])
        costs: list[dict[int, float]] = [{} for _ in frees]
        alive = [i for i in range(len(frees)) if states[i][1] < best_cost]
        for frames in rounds:  # each frame in one round: its VPs found once
            if not alive or not frames:
                break
            chosen = [probe[j] for j in frames]
            chosen_vps = [fit_rack_vanishing_points(obs) for obs, _, _ in chosen]
            starts, keys = [], []
            for i in alive:
                self._restore(states[i][0])
                starts += self._probe_starts(chosen, vps=chosen_vps)
                keys += [(i, j) for j in frames]
            for (i, j), c in zip(keys, self._best_start_costs(starts), strict=True):
                costs[i][j] = c
            alive = [i for i in alive if states[i][1] + sum(costs[i].values()) < best_cost]
        for i in alive:  # fully scored: compared in candidate order, as ever
            cost = states[i][1]
            for j in range(len(probe)):  # summed in the frames' own order
                cost += costs[i][j]
            if cost < best_cost:
                best, best_cost = states[i][0], cost
        return best

    def _best_start_costs(self, frames: list[list[LevelStart]]) -> list[float]:
        """Each frame's cost at its best start (px^2), all of them fitted in one batch."""
        flat = [start for starts in frames for start in starts]
        costs = iter(level_costs(flat, self.dims, self.fit_loss).tolist())
        return [min([next(costs) for _ in starts]) for starts in frames]

    def _placement_cost(self) -> float:
        """The installed camera placement's prior on the arm-plane offset at the current
        state, in the fits' units (0 without a placement)."""
        if self.placement is None:
            return 0.0
        p = self.placement
        return ((self.s[6] - p.left_of_arm_m) / p.tolerance_m) ** 2

    def _probe_starts(
        self, frames, theta_shift_deg: float | None = None, vps=None
    ) -> list[list[LevelStart]]:
        """Each buffered frame's level-fit starts at the current state.

        With ``theta_shift_deg`` each frame starts from its buffered fit turned by that
        much (the state's mount axis was turned the other way); else from its own VPs
        ``vps`` (one ``fit_rack_vanishing_points`` per frame; or a bracket), as
        ``_solve_local`` starts a frame without a neighbour."""
        cam, Rb, d = self.camera, self.mount_rotation, self.arm_plane_offset_m
        out = []
        last, self.last = self.last, None  # not from a neighbour's answer
        try:
            for i, (obs, fit, _) in enumerate(frames):
                if theta_shift_deg is not None:
                    theta0 = fit.rack_angle_deg + theta_shift_deg
                    out.append([LevelStart(obs, cam, Rb, d, theta0, fit.t)])
                    continue
                starts = []
                for theta0 in self._initial_angles(obs, cam, Rb, vps[i]):
                    R0 = Rb @ rot_z(np.deg2rad(theta0))
                    t0 = translation_given_rotation(obs, R0, cam, self.dims)
                    starts.append(LevelStart(obs, cam, Rb, d, theta0, t0))
                out.append(starts)
        finally:
            self.last = last
        return out

    def _turn_mount(self, turn_deg: float) -> None:
        """Turn the shared mount rotation about its own up axis (a candidate state)."""
        Rb = self.mount_rotation @ rot_z(np.deg2rad(turn_deg))
        # the arm plane turns with the axis: re-place it through the racks seen so far
        d = float(np.mean([Rb[:, 0] @ fit.t for _, fit, _ in self.buffer]))
        self.R_b0 = Rb
        self.s = self.s.copy()
        self.s[3:6] = 0.0
        self.s[6] = d
        self.prior_mean = self.s.copy()
        if self.placement is not None:
            self.prior_mean[6] = self.placement.left_of_arm_m
        self.info = self.prior_info.copy()
        self.lin = -self.info @ self.prior_mean

    def _snapshot(self):
        return (
            self.R_b0.copy(),
            self.s.copy(),
            self.info.copy(),
            self.lin.copy(),
            self.prior_info.copy(),
            self.prior_mean.copy(),
            list(self.buffer),
        )

    def _restore(self, snap) -> None:
        (self.R_b0, self.s, self.info, self.lin, self.prior_info, self.prior_mean, buf) = (
            snap[0].copy(),
            snap[1].copy(),
            snap[2].copy(),
            snap[3].copy(),
            snap[4].copy(),
            snap[5].copy(),
            list(snap[6]),
        )
        self.buffer = buf
