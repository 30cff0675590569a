"""Relinearising a sequence's camera: every buffered frame re-fitted at the current
shared state and its information summed again (Triggs et al., "Bundle adjustment: a
modern synthesis", 2000, sec. 6.1 and 10), and one frame's information on the shared
state with its own parameters eliminated (the Schur complement).  A mixin of
:class:`~vibrack.geometry.sequence.SequenceSolver` (its state: ``s``, ``R_b0``,
``info``, ``lin``, the priors, the frame buffer, ``fit_loss``).

Shapes: the shared state s (7,) = log f, cx, cy, the mount rotation's correction
omega (3, rad), the arm-plane offset d (m); a frame's own (theta rad, a m, b m).
"""

from __future__ import annotations

import numpy as np

from vibrack.geometry.least_squares import robust_weights, rodrigues_batch
from vibrack.geometry.level_batch import LevelStart, fit_level_batch
from vibrack.geometry.rack_pose import RackPoseFit, RackProjector, rot_z_batch
from vibrack.keypoints import RackObservation


class Relinearisation:
    """Re-fitting the buffered frames and their information on the shared state."""

    def _relinearise(self, iterations: int = 2) -> None:
        """Gauss-Newton on s over every buffered frame, each re-fitted at the current s."""
        for _ in range(iterations):
            info = self.prior_info.copy()
            grad = self.prior_info @ (self.s - self.prior_mean)
            self._refit_buffer()
            gate = self._gate_px([fit.rms_px for _, fit, _ in self.buffer])
            used = 0
            for obs, fit, _ in self.buffer:
                if fit.rms_px <= gate:  # a frame fitted into a wrong minimum stays out
                    H, g = self._marginal(obs, fit)
                    info += H
                    grad += g
                    used += 1
            self.info = info
            self.lin = grad - info @ self.s
            self.s = np.linalg.solve(self.info, -self.lin)
            self.frames_fused = used

    def _refit_buffer(self) -> None:
        """Every buffered frame re-fitted at the current state from its last fit (what
        ``_solve_local(obs, fit)`` gives each), all in one batch (``level_batch``)."""
        cam, Rb, d = self.camera, self.mount_rotation, self.arm_plane_offset_m
        starts = [
            LevelStart(obs, cam, Rb, d, fit.rack_angle_deg, fit.t) for obs, fit, _ in self.buffer
        ]
        for i, fit in enumerate(fit_level_batch(starts, self.dims, self.fit_loss)):
            obs, _, free = self.buffer[i]
            self.buffer[i] = (obs, fit, free)

    def _marginal(self, obs: RackObservation, fit: RackPoseFit, with_gain: bool = False):
        """(H, g): the frame's Gauss-Newton information and gradient on s at the current
        s, its own (theta, a, b) eliminated by the Schur complement; with ``with_gain``
        also G = Hll^-1 Hls (3, 7), how the local parameters follow s."""
        proj = RackProjector(self.dims, obs.xy, obs.confidence, (0.0, 0.0))
        Rb = self.mount_rotation
        local = [np.deg2rad(fit.rack_angle_deg), fit.t @ Rb[:, 1], fit.t @ Rb[:, 2]]
        x0 = np.concatenate([self.s, local])
        steps = np.array([1e-6, 1e-4, 1e-4, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
        probes = np.vstack([x0, x0 + np.diag(steps)])
        R_b = self.R_b0[None] @ rodrigues_batch(probes[:, 3:6])
        R = R_b @ rot_z_batch(probes[:, 7])
        t = (
            probes[:, 6:7] * R_b[:, :, 0]
            + probes[:, 8:9] * R_b[:, :, 1]
            + probes[:, 9:10] * R_b[:, :, 2]
        )
        r_all = proj.residuals(R, t, np.exp(probes[:, 0]), R_b, probes[:, 1:3])
        r = r_all[0]
        J = (r_all[1:] - r[None]).T / steps[None]
        sw = np.sqrt(robust_weights(r, self.fit_loss))
        n_shared = len(self.s)
        Js, Jl, rw = J[:, :n_shared] * sw[:, None], J[:, n_shared:] * sw[:, None], r * sw
        Hll_inv = np.linalg.inv(Jl.T @ Jl + 1e-12 * np.eye(Jl.shape[1]))
        Hls = Jl.T @ Js
        S = Hls.T @ Hll_inv
        H, g = Js.T @ Js - S @ Hls, Js.T @ rw - S @ (Jl.T @ rw)
        if with_gain:
            return H, g, Hll_inv @ Hls
        return H, g
