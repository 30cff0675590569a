"""The camera's installed placement (its offset from the arm plane) as a prior: the
convention agrees with the solver's own estimate, it fixes a camera's first frames,
and a wrong measurement costs accuracy but does not break the sequence."""

import numpy as np
import pytest

from vibrack.geometry import AngleEstimator, CameraPlacement, rack_angle_error_deg
from vibrack.geometry.synthetic import CabRig, cab_sequence


def _errors(frames, placement):
    est = AngleEstimator(placement=placement)
    errs = []
    for fr in frames:
        r = est.solve(fr.obs)
        errs.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)) if r.ok else np.nan)
    return np.array(errs), est


def _rigs(n, seed, frames=40, noise_px=1.0):
    out = []
    for i in range(n):
        rng = np.random.default_rng(seed + i)
        rig = CabRig.random(rng)
        out.append((rig, cab_sequence(rng, frames, noise_px, rig=rig, sequence="c")))
    return out


def test_left_of_arm_is_the_solvers_own_arm_plane_offset():
    """Without a prior the settled solver finds d = the rig camera's y (left) in the
    machine frame: the sign and the meaning of ``left_of_arm_m`` (measured 1 cm)."""
    for rig, frames in _rigs(3, 510, frames=40):
        _, est = _errors(frames, None)
        solver = next(iter(est._sequences.values()))
        assert solver.state.s[6] == pytest.approx(rig.position[1], abs=0.08)


def test_a_measured_placement_fixes_the_first_frames():
    """At 1 px the first three frames of 8 cameras: without the placement mean 2.7 deg
    (refused where too uncertain); with it under 1.5 deg mean and 4 deg max (measured
    1.0 / 2.0)."""
    first_without, first_with = [], []
    for rig, frames in _rigs(8, 500, frames=3):
        first_without.append(_errors(frames, None)[0])
        first_with.append(_errors(frames, CameraPlacement(rig.position[1]))[0])
    assert np.nanmean(first_with) < 1.5 and np.nanmax(first_with) < 4.0, first_with
    assert np.nanmean(first_without) > 2 * np.nanmean(first_with)


def test_a_wrong_measurement_is_outweighed_by_the_images():
    """A tape error of 0.3 m (6 sigma): first frames a few degrees off, and once 30
    frames are fused still about 1 deg (measured 0.99 mean at 1 px)."""
    later = []
    for rig, frames in _rigs(4, 520, frames=50):
        errs, _ = _errors(frames, CameraPlacement(rig.position[1] + 0.3))
        assert np.nanmax(errs[:3]) < 8.0
        later.append(errs[30:])
    assert np.nanmean(later) < 1.5


@pytest.mark.parametrize("left, tol", [(float("nan"), 0.05), (35.0, 0.05), (0.7, 0.0), (0.7, -1)])
def test_a_placement_that_is_not_metres_is_refused(left, tol):
    with pytest.raises(ValueError, match="metres"):
        CameraPlacement(left, tol)
