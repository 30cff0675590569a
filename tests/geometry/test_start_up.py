"""A camera's start-up frames answered again once the camera is known
(``vibrack.geometry.start_up``), on recorded detections of two fresh seeds whose
cameras started with the rack half hidden, and on synthetic sequences."""

from pathlib import Path

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.sequence import OUTLIER_CHECK_AFTER
from vibrack.geometry.synthetic import cab_sequence
from vibrack.keypoints import RackObservation
from vibrack.pipeline import keypoint_weights

DATA = Path(__file__).parent / "data"


def recorded(name: str):
    """(estimator with the seed's installed placement, observations, true angles)."""
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario

    rec = np.load(DATA / name)
    placement = installed_camera_placement(load_scenario(None, seed=int(rec["seed"])))
    W, H = (int(v) for v in rec["size"])
    obs = [
        RackObservation(kp[:, :2], keypoint_weights(kp), (W, H), id=i, sequence="r", t=float(t))
        for i, (kp, t) in enumerate(zip(rec["kp"].astype(float), rec["t"], strict=True))
    ]
    return AngleEstimator(placement=placement), obs, rec["truth"]


@pytest.mark.parametrize(
    ("name", "worst_first_deg"),
    # the first answers' worst error, measured: 15.1 (3345) and 8.4 (5567) degrees
    [("seed3345_run2_start.npz", 10.0), ("seed5567_run1_start.npz", 7.0)],
)
def test_start_up_frames_of_a_half_hidden_rack_are_answered_again_within_2_deg(
    name, worst_first_deg
):
    """Recorded detections of a camera's first 5 s (hidden junctions 5-23 px off): the
    first answers are many degrees off, the revised ones (given once 8 frames are
    fused) within 2 degrees (measured 0.1-1.4), each frame revised once."""
    est, frames, truth = recorded(name)
    first, revised = {}, {}
    for obs in frames:
        r = est.solve(obs)
        assert r.ok, r.message
        first[obs.id] = r.angle_deg
        for rev in est.start_up_revisions("r"):
            assert rev.id not in revised and rev.extra["start_up"] == "revised"
            revised[rev.id] = rev
    assert sorted(revised) == list(range(OUTLIER_CHECK_AFTER))  # no later frame is kept
    assert not est.start_up_pending("r")
    err_first = [abs(rack_angle_error_deg(first[i], truth[i])) for i in revised]
    err_revised = [abs(rack_angle_error_deg(revised[i].angle_deg, truth[i])) for i in revised]
    assert max(err_first) > worst_first_deg, np.round(err_first, 2)
    assert max(err_revised) < 2.0, np.round(err_revised, 2)


def test_revisions_wait_for_the_camera_and_come_once():
    rng = np.random.default_rng(61)
    est = AngleEstimator()
    frames = cab_sequence(rng, OUTLIER_CHECK_AFTER + 4, 1.0, sequence="c")
    got = []
    for k, fr in enumerate(frames):
        assert est.solve(fr.obs).ok
        rev = est.start_up_revisions("c")
        if k < OUTLIER_CHECK_AFTER - 1:
            assert rev == [] and est.start_up_pending("c")
        got += rev
    assert len(got) == OUTLIER_CHECK_AFTER and not est.start_up_pending("c")
    assert [r.t for r in got] == [fr.obs.t for fr in frames[:OUTLIER_CHECK_AFTER]]
    for r, fr in zip(got, frames, strict=False):
        assert r.ok and abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)) < 3.0


def test_dropped_start_up_frames_are_not_revised_and_other_sequences_are_kept_apart():
    rng = np.random.default_rng(62)
    est = AngleEstimator()
    a = cab_sequence(rng, OUTLIER_CHECK_AFTER + 1, 1.0, sequence="a")
    b = cab_sequence(rng, 3, 1.0, sequence="b")
    for fr in b:
        est.solve(fr.obs)
    est.solve(a[0].obs)
    est.drop_start_up("a")
    assert not est.start_up_pending("a") and est.start_up_pending("b")
    for fr in a[1:]:
        est.solve(fr.obs)
    assert [r.t for r in est.start_up_revisions("a")] == [
        fr.obs.t for fr in a[1:OUTLIER_CHECK_AFTER]
    ]
    assert est.start_up_revisions("b") == []  # b's camera is not known yet
    paper = AngleEstimator("paper")
    paper.solve(a[0].obs)
    assert not paper.start_up_pending("a") and paper.start_up_revisions("a") == []


def start_up_from_guesses(monkeypatch=None, last_resort_max=None, name="seed7747_run1_to6s.npz"):
    """(first, revised {t: result}, truth {t: deg}) of a recorded camera start-up: by
    default fresh seed 7747, run 1, to 6 s (float pose model): the camera's first frame
    (0.5 s; at 0 s no rack) has three sure points, one of them 44 px off, and is
    answered from guessed points."""
    from vibrack.geometry import start_up
    from vibrack.pipeline import solve_with_second_look
    from vibrack.pipeline.sources import Frame
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario

    from .recorded import CachedLooks

    if last_resort_max is not None:
        monkeypatch.setattr(start_up, "MAX_OUTLIERS", last_resort_max)
    rec = np.load(DATA / name)
    seed = int(rec["seed"]) if "seed" in rec else 7747
    est = AngleEstimator(placement=installed_camera_placement(load_scenario(None, seed=seed)))
    W, H = (int(v) for v in rec["size"])
    first, revised, truth = {}, {}, {}
    for i, (kp, t) in enumerate(zip(rec["kp"], rec["t"], strict=True)):
        if np.isnan(kp).all():
            continue
        frame = Frame(i, float(t), np.zeros((H, W, 1), np.uint8))
        r, _ = solve_with_second_look(est, kp, frame, CachedLooks(rec["kp_looks"][i]), "r")
        first[float(t)], truth[float(t)] = r, float(rec["truth"][i])
        revised.update({rev.t: rev for rev in est.start_up_revisions("r")})
    return first, revised, truth


def test_a_start_up_frame_found_from_guesses_is_answered_again_from_its_sure_points():
    """Revised at the known camera, 0.5 s's sure points do not fit (one is 44 px off) and
    seven guesses are too many for the last resort: refused, not answered 35 deg off
    from the guesses; every other revised frame within 3 deg."""
    first, revised, truth = start_up_from_guesses()
    assert first[0.5].ok  # the first answer, from the guesses
    assert revised[0.5].reason == "inconsistent_keypoints", revised[0.5]
    others = [
        abs(rack_angle_error_deg(r.angle_deg, truth[t])) for t, r in revised.items() if t != 0.5
    ]
    assert len(others) >= OUTLIER_CHECK_AFTER - 1 and max(others) < 3.0, others


def test_without_the_last_resort_limit_the_guesses_answer_it_far_off(monkeypatch):
    """The limit on guesses is what refuses it (so the test above can fail)."""
    _, revised, truth = start_up_from_guesses(monkeypatch, last_resort_max=10)
    assert revised[0.5].ok
    assert abs(rack_angle_error_deg(revised[0.5].angle_deg, truth[0.5])) > 20.0


FEW_SEEN_START = "seed4153_run3_to6s.npz"


def test_a_start_up_frame_with_three_seen_points_is_revised_near_its_truth():
    """Seed 4153, run 3 (8-bit pose model): the camera's first frame (rack at 0 deg) has
    three sure points, all within 1 px, and is answered from guesses; its revision
    starts from the answer the camera was found at (31 deg away), whose fit sits in a
    wrong minimum (41 deg off, 19 px RMS); a good fit is looked for from the bracket
    (measured 0.1 deg off).  Every revised frame within 2 deg."""
    first, revised, truth = start_up_from_guesses(name=FEW_SEEN_START)
    assert first[0.0].ok and sorted(revised)[0] == 0.0
    errs = {t: abs(rack_angle_error_deg(r.angle_deg, truth[t])) for t, r in revised.items()}
    assert all(r.ok for r in revised.values()) and max(errs.values()) < 2.0, errs


def test_from_a_wrong_start_that_frame_is_refused_not_answered_far_off(monkeypatch):
    """With a bracket whose one start (-60 deg) falls into the same wrong minimum, the
    revision's fit stays there; the gate a later frame gets (too few cuboid points to
    leave one out) refuses it rather than answer 41 deg off (so the test above can
    fail, and the gate is tested)."""
    from vibrack.geometry import sequence

    monkeypatch.setattr(sequence, "BRACKET_DEG", (-60.0,))
    _, revised, _ = start_up_from_guesses(name=FEW_SEEN_START)
    assert revised[0.0].reason == "inconsistent_keypoints", revised[0.0]
