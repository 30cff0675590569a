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

from dataclasses import replace

import numpy as np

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
        not steer the camera for the rest of the sequence.
        """
        frees = sorted((b[2] for b in self.buffer if b[2] is not None), key=lambda f: f.rms_px)[
            :RESTART_CANDIDATES
        ]
        probe = self.buffer[:: max(1, len(self.buffer) // SCORE_FRAMES)][:SCORE_FRAMES]
        saved = self._snapshot()
        # the current state first, in full; the other candidates then score its most
        # costly frames first, so that a worse one passes the bound sooner (the order
        # only decides where scoring stops: a full score is summed in buffer order)
        first = np.zeros(len(probe))
        best_cost = self._score(probe, -0.0, costs_out=first)
        best, order = self._snapshot(), np.argsort(-first, kind="stable")
        for turn in HEADING_TURNS_DEG:
            self._restore(saved)
            self._turn_mount(turn)
            cost = self._score(probe, -turn, bound=best_cost, order=order)
            if cost < best_cost:
                best_cost, best = cost, self._snapshot()
        for free in frees:
            self._restore(saved)
            self._set_state(free)
            cost = self._score(probe, bound=best_cost, order=order)
            if cost < best_cost:
                best_cost, best = cost, self._snapshot()
        self._restore(best)
        self._relinearise()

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

    def _score(
        self,
        frames,
        theta_shift_deg: float | None = None,
        bound: float = float("inf"),
        order=None,
        costs_out: np.ndarray | None = None,
    ) -> float:
        """Robust cost (px^2) of the given buffered frames fitted at the current state.

        With ``theta_shift_deg`` each frame starts from its buffered fit turned by that
        much (the state's mount axis was turned the other way); else from its own VPs.
        Stops at the first frame that takes the sum past ``bound`` (a better candidate's
        cost; every term is >= 0, so the winner is the same) and returns that partial
        sum: a restart scored all ten candidates in full and cost ~100 ms.  ``order``:
        the frames' indices in the order to score them (default: as given); a full
        score is the same sum either way, added up in the frames' own order.
        ``costs_out``: filled with each frame's cost (a full score only).
        """
        prior, last = 0.0, self.last
        if self.placement is not None:  # the installed offset's prior, in the same units
            p = self.placement
            prior = ((self.s[6] - p.left_of_arm_m) / p.tolerance_m) ** 2
        self.last = None  # not from a neighbour's answer
        costs, partial = [0.0] * len(frames), prior
        for i in range(len(frames)) if order is None else order:
            if partial >= bound:
                self.last = last
                return partial
            obs, fit, _ = frames[i]
            if theta_shift_deg is None:
                costs[i] = self._solve_local(obs).lsq.cost
            else:
                warm = replace(fit, rack_angle_deg=fit.rack_angle_deg + theta_shift_deg)
                costs[i] = self._solve_local(obs, warm).lsq.cost
            partial += costs[i]
        self.last = last
        if costs_out is not None:
            costs_out[:] = costs
        cost = prior
        for c in costs:  # in the frames' own order, as ever
            cost += c
        return cost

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
