import json

import numpy as np
import pytest

from vibrack.errors import InputFormatError
from vibrack.keypoints import observation_to_record, parse_keypoints_line

GOOD = {
    "id": "a",
    "image_size": [640, 480],
    "keypoints": [[10.0 * i, 5.0 * i, 0.9] for i in range(10)],
}


def test_round_trip_keeps_extra_fields():
    rec = dict(GOOD, sequence="cam", t=1.5, camera="cab")
    obs = parse_keypoints_line(json.dumps(rec))
    assert obs.sequence == "cam" and obs.t == 1.5 and obs.extra == {"camera": "cab"}
    assert observation_to_record(obs) == rec


def test_null_coordinates_mean_missing():
    rec = json.loads(json.dumps(GOOD))
    rec["keypoints"][3] = [None, None, 0.8]
    obs = parse_keypoints_line(json.dumps(rec))
    assert not obs.visible[3] and obs.visible.sum() == 9


def test_a_sequence_with_null_coordinates_is_solved_without_a_traceback():
    """A keypoints file writes a missing point as [null, null, 0]. Its coordinates were
    read as NaN and kept, and a camera's start-up frame then fed them, weighted 0, to
    the vanishing-point fit, where 0 x NaN is NaN: the SVD failed and ``vibrack angle``
    stopped with a traceback at the first such frame of a sequence (found on a
    generated sequence written as a file). A missing point's NaN is now 0."""
    from vibrack.geometry import AngleEstimator
    from vibrack.geometry.sequences import SequenceSpec, generic_sequence

    _, seq = generic_sequence(
        np.random.default_rng(5), 14, SequenceSpec(noise_px=2.0), sequence="c"
    )
    est = AngleEstimator()
    nulls = 0
    for fr in seq:
        rec = observation_to_record(fr.obs)
        for k, c in enumerate(fr.obs.confidence):
            if c == 0:
                rec["keypoints"][k] = [None, None, 0.0]
                nulls += 1
        result = est.solve(parse_keypoints_line(json.dumps(rec)))
        assert result.ok or result.reason in ("uncertain_angle", "missing_keypoints")
    assert nulls > 0


def test_the_arms_reading_round_trips():
    rec = dict(GOOD, sequence="cam", arm_m=[6.2, None])
    obs = parse_keypoints_line(json.dumps(rec))
    assert observation_to_record(obs)["arm_m"] == [6.2, None]


@pytest.mark.parametrize(
    "line, message",
    [
        ("{not json", "not JSON"),
        ("[1, 2]", "JSON object"),
        (json.dumps({"image_size": [640, 480]}), "missing field 'keypoints'"),
        (json.dumps(dict(GOOD, keypoints=GOOD["keypoints"][:9])), "10 rows, got 9"),
        (json.dumps(dict(GOOD, image_size=[640])), r"image_size must be \[W, H\]"),
        (json.dumps(dict(GOOD, image_size=[0, 480])), "positive"),
        (json.dumps(dict(GOOD, keypoints=[[1, 2, 3, 4]] * 10)), r"\[x, y, c\]"),
        (json.dumps(dict(GOOD, keypoints=[["a", 2, 1]] * 10)), "numbers"),
        (json.dumps(dict(GOOD, keypoints=[[1, 2, 1.5]] * 10)), r"\[0, 1\]"),
        (
            '{"image_size": [640, 480], "keypoints": '
            + json.dumps([[1, 2, 1]] * 9)[:-1]
            + ", [NaN, 1, 1]]}",
            "NaN",
        ),
        (json.dumps(dict(GOOD, t="soon")), "t must be a number"),
    ],
)
def test_malformed_lines_raise_a_named_error(line, message):
    with pytest.raises(InputFormatError, match=message) as err:
        parse_keypoints_line(line)
    assert err.value.reason == "invalid_input"


def test_xy_shape_is_checked():
    from vibrack.keypoints import RackObservation

    with pytest.raises(InputFormatError, match=r"shape \(10, 2\), got \(9, 2\)"):
        RackObservation(xy=np.zeros((9, 2)), confidence=np.ones(10), image_size=(1, 1))
