"""Level fits in a batch (``geometry.level_batch``) against fit_level one at a time, and a
sequence's restart (``restart.RestartCandidates``: batched, its frames' own fits ruled
out early) against every candidate scored in full one fit at a time."""

import copy
from dataclasses import replace

import numpy as np
import pytest

from vibrack.geometry.level_batch import LevelStart, fit_level_batch, level_costs
from vibrack.geometry.rack_pose import RackProjector, fit_level
from vibrack.geometry.restart import HEADING_TURNS_DEG, RESTART_CANDIDATES, SCORE_FRAMES
from vibrack.geometry.sequence import FIT_LOSS, SequenceSolver
from vibrack.geometry.synthetic import cab_sequence
from vibrack.rack import DEFAULT_RACK


def solver_after(frames, n: int) -> SequenceSolver:
    solver = SequenceSolver()
    for fr in frames[:n]:
        solver.step(fr.obs)
    return solver


def starts_of(rng, solver, frames) -> list[LevelStart]:
    """Starts at the solver's camera: from near the answer, turned, and far off, some
    frames with keypoints hidden, one with a rack origin placed behind the camera."""
    out = []
    for k, fr in enumerate(frames):
        obs = fr.obs
        if k % 3 == 1:  # three points not seen
            conf = obs.confidence.copy()
            conf[rng.choice(np.arange(2, 10), 3, replace=False)] = 0.0
            obs = replace(obs, confidence=conf)
        fit = solver._solve_local(obs)
        for turn in (0.0, 8.0, -45.0, 120.0):
            t0 = fit.t + rng.normal(0.0, 0.2, 3)
            if k == 4 and turn == 120.0:
                t0 = -fit.t  # behind the camera: the large residuals of such points
            out.append(
                LevelStart(obs, solver.camera, solver.mount_rotation, solver.arm_plane_offset_m,
                           fit.rack_angle_deg + turn, t0)
            )  # fmt: skip
    return out


def test_a_batch_of_level_fits_is_fit_level_one_at_a_time():
    rng = np.random.default_rng(5)
    frames = cab_sequence(rng, 40, 2.0, sequence="b")
    solver = solver_after(frames, 20)
    starts = starts_of(rng, solver, frames[20:40])
    batch = fit_level_batch(starts, DEFAULT_RACK, FIT_LOSS)
    assert len(batch) == len(starts)
    for s, got in zip(starts, batch, strict=True):
        proj = RackProjector(DEFAULT_RACK, s.obs.xy, s.obs.confidence, s.camera.principal_point)
        want = fit_level(proj, s.mount_rotation, s.t0, s.camera.focal_px, s.theta0_deg,
                         s.arm_plane_offset_m, loss=FIT_LOSS)  # fmt: skip
        assert got.rack_angle_deg == pytest.approx(want.rack_angle_deg, abs=1e-9)
        np.testing.assert_allclose(got.t, want.t, atol=1e-9)
        np.testing.assert_allclose(got.R, want.R, atol=1e-12)
        assert got.lsq.cost == pytest.approx(want.lsq.cost, rel=1e-9, abs=1e-9)
        assert got.lsq.iterations == want.lsq.iterations
        assert got.rms_px == pytest.approx(want.rms_px, rel=1e-9)
        assert got.angle_std_deg == pytest.approx(want.angle_std_deg, rel=1e-7)
        np.testing.assert_allclose(got.lsq.residuals, want.lsq.residuals, atol=1e-7)
    costs = level_costs(starts, DEFAULT_RACK, FIT_LOSS)
    np.testing.assert_allclose(costs, [f.lsq.cost for f in batch], rtol=1e-12)
    # the starts far off do not all end where the near ones do: the test sees minima
    assert np.ptp([f.lsq.cost for f in batch]) > 1.0
    assert fit_level_batch([], DEFAULT_RACK, FIT_LOSS) == []


def full_scores(solver: SequenceSolver) -> list[tuple[str, float]]:
    """Every restart candidate's cost, each probe frame fitted by ``_solve_local`` one at
    a time and summed in full (the restart's rule without batches or bounds)."""
    frees = sorted((b[2] for b in solver.buffer if b[2] is not None), key=lambda f: f.rms_px)[
        :RESTART_CANDIDATES
    ]
    probe = solver.buffer[:: max(1, len(solver.buffer) // SCORE_FRAMES)][:SCORE_FRAMES]
    saved = solver._snapshot()
    out = []

    def score(label, shift):
        cost, last = solver._placement_cost(), solver.last
        solver.last = None
        for obs, fit, _ in probe:
            if shift is None:
                cost += solver._solve_local(obs).lsq.cost
            else:
                warm = replace(fit, rack_angle_deg=fit.rack_angle_deg + shift)
                cost += solver._solve_local(obs, warm).lsq.cost
        solver.last = last
        out.append((label, cost, solver._snapshot()))

    score("current", -0.0)
    for turn in HEADING_TURNS_DEG:
        solver._restore(saved)
        solver._turn_mount(turn)
        score(f"turn {turn}", -turn)
    for k, free in enumerate(frees):
        solver._restore(saved)
        solver._set_state(free)
        score(f"free {k}", None)
    solver._restore(saved)
    return out


# the state turned off its heading first, so that the winners differ: the current state
# (11, 0), a turn (12, 20: -20; 15, 90: -45) and each of the frames' own fits (11, 20:
# the second; 12, 90: the third; 13, 90: the first)
@pytest.mark.parametrize(
    "seed, off_deg", [(11, 0), (11, 20), (12, 20), (12, 90), (13, 90), (15, 90)]
)
def test_a_restart_picks_the_candidate_full_scores_pick(seed, off_deg):
    rng = np.random.default_rng(seed)
    frames = cab_sequence(rng, 12, 2.0, sequence="r")
    solver = solver_after(frames, 8)  # its buffer holds eight frames and their own fits
    if off_deg:
        solver._turn_mount(off_deg)
    scores = full_scores(solver)
    best = min(range(len(scores)), key=lambda i: (scores[i][1], i))  # the first of equals
    reference = copy.deepcopy(solver)
    reference._restore(scores[best][2])
    reference._relinearise()  # what a restart does from the winner
    solver._restart_from_best()
    np.testing.assert_allclose(solver.s, reference.s, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(solver.R_b0, reference.R_b0, atol=1e-12)
    assert len({round(c, 6) for _, c, _ in scores}) > 1  # the candidates differ
