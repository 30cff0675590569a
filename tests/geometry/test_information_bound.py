"""The causal information bound on a generated frame's angle
(``vibrack.evaluate.information_bound``), and the estimator's stated sigma against it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from vibrack.evaluate.information_bound import (
    _N_CAMERA,
    _prior_information,
    causal_theta_bound_deg,
    keypoints_px,
    mount_position_m,
)
from vibrack.geometry import AngleEstimator
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG
from vibrack.rack import DEFAULT_RACK


def _distinct_frames(seed: int, noise_px: float, n: int = 6):
    """``n`` frames of a generated sequence, each at its own angle (so its own unknowns
    under the ``"holds"`` knowledge)."""
    spec = SequenceSpec(noise_px=noise_px, outlier_rate=0.0, occlusion_rate=0.0)
    rig, seq = generic_sequence(np.random.default_rng(seed), 120, spec, sequence="c")
    kept = [seq[0]]
    for fr in seq:
        if len(kept) < n and abs(fr.angle_deg - kept[-1].angle_deg) > 5.0:
            kept.append(fr)
    return rig, kept


def test_bound_matches_the_spread_of_a_map_fit():
    """Over noise draws (and prior centres drawn from the priors), a plain MAP fit of the
    camera and every frame's angle and mount spreads the last angle as the bound says:
    the Fisher information is assembled right (a wrong angle column fails it)."""
    noise = 0.5
    rig, frames = _distinct_frames(72_007, noise)
    bound = causal_theta_bound_deg(rig, frames, noise, "holds")[-1]
    truth = np.concatenate([np.zeros(_N_CAMERA)]
                           + [np.r_[fr.angle_deg, mount_position_m(rig, fr, DEFAULT_RACK)] for fr in frames])  # fmt: skip
    prior_sigma = 1.0 / np.sqrt(_prior_information(rig, DEFAULT_SOLVER_CONFIG))
    rng = np.random.default_rng(11)
    last = []
    for _ in range(150):
        observed = [keypoints_px(rig, np.zeros(_N_CAMERA), fr.angle_deg, mount_position_m(rig, fr, DEFAULT_RACK))
                    + rng.normal(0.0, noise, (10, 2)) for fr in frames]  # fmt: skip
        centre = rng.normal(0.0, prior_sigma)

        def residuals(z, observed=observed, centre=centre):
            camera, per_frame = z[:_N_CAMERA], z[_N_CAMERA:].reshape(-1, 3)
            r = [(keypoints_px(rig, camera, p[0], p[1:]) - u).ravel() / noise
                 for p, u in zip(per_frame, observed, strict=True)]  # fmt: skip
            return np.concatenate(r + [(camera - centre) / prior_sigma])

        fit = least_squares(residuals, truth, x_scale="jac")
        last.append(fit.x[-3] - truth[-3])
    spread = float(np.std(last))
    assert spread == pytest.approx(bound, rel=0.2), (spread, bound)


def test_more_knowledge_never_loosens_the_bound():
    """Knowing every step bounds tighter than knowing the holds only, and with every
    step known the bound never widens as frames accumulate (they inform the same
    unknowns)."""
    spec = SequenceSpec(noise_px=2.0, outlier_rate=0.02)
    rig, seq = generic_sequence(np.random.default_rng(72_003), 60, spec, sequence="c")
    holds = causal_theta_bound_deg(rig, seq, 2.0, "holds")
    motion = causal_theta_bound_deg(rig, seq, 2.0, "motion")
    assert np.all(motion <= holds * (1 + 1e-6))
    assert np.all(np.diff(motion) <= 1e-6 * motion[1:])
    assert holds[-1] < holds[0] / 3  # a camera is learnt


def test_stated_sigma_is_not_below_the_all_motion_bound():
    """No estimator knows more than every step of the rack and the mount, so an answer
    whose stated sigma is below that bound is over-confident by construction.  On the
    tuning seeds the smallest ratio of stated sigma to the bound was 1.5 (3 px) and 1.8
    (1 px) over 12 sequences each."""
    for seed in (72_007, 72_004):
        spec = SequenceSpec(noise_px=3.0, outlier_rate=0.02)
        rig, seq = generic_sequence(np.random.default_rng(seed), 120, spec, sequence="c")
        est = AngleEstimator("robust")
        sigma = []
        for fr in seq:
            r = est.solve(fr.obs)
            sigma.append(r.angle_std_deg if r.ok else np.nan)
        ratio = np.asarray(sigma) / causal_theta_bound_deg(rig, seq, 3.0, "motion")
        assert np.nanmin(ratio) >= 1.0, (seed, np.nanmin(ratio))


def test_bad_arguments_say_what_to_give():
    rig, frames = _distinct_frames(72_000, 1.0)
    with pytest.raises(ValueError, match="give one of holds, motion"):
        causal_theta_bound_deg(rig, frames, 1.0, "everything")
    with pytest.raises(ValueError, match="noise above 0"):
        causal_theta_bound_deg(rig, frames, 0.0)
