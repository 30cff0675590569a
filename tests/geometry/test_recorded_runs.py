"""Recorded runs of the shipped detector's keypoints (``tests/geometry/data``, cut from
``benchmarks/cached_detections.py cache`` of fresh simulator seeds), each one a camera
whose frames once went wrong, replayed through the pipeline's solve (further looks
included, ``tests.geometry.recorded``) with the camera's installed placement given.

Each case tells what happened in the frames and what the sequence estimator must now
do: answer them within its stated uncertainty, or refuse them.  The limits are the
measured figures with a margin; the error figures are first answers (the pipeline
revises a camera's start-up frames afterwards)."""

from dataclasses import dataclass
from pathlib import Path

import pytest

from .recorded import replay_recording

DATA = Path(__file__).parent / "data"


@dataclass(frozen=True)
class Case:
    """A recording, and what its replay must show: from ``settled_s`` on every answer
    within ``max_err_deg`` and at most ``max_refused`` refusals in the whole run; no
    answer more than 10 deg off with a stated sigma under 5 deg, except ``known_off``
    (times, s) the docstring of the case explains."""

    file: str
    story: str
    settled_s: float
    max_err_deg: float
    max_refused: int
    known_off: tuple[float, ...] = ()


CASES = [
    Case(
        "held_view.npz",
        "A rack at rest at 57 deg for 16 s, 1 of 10 keypoints out of "
        "sight: frame after frame the same view's detection errors pulled the camera "
        "and the answers drifted from 0.7 to 1.6 deg off.  Now the repeated view adds "
        "little (its errors correlate), and the hold stays within 0.7 deg.",
        5.0,
        1.0,
        2,
    ),
    Case(
        "pulled_junctions_in_a_hold.npz",
        "A held rack whose pose model pulled junctions "
        "onto the wrong rods at 5.5 s: all ten points seen, fitting a pose 20 deg off "
        "at four noise sigmas.  The misfit widens that answer's sigma to ~10 deg (the "
        "honest +/-, not a confident 20 deg); the rest of the hold is within 0.5 deg.",
        6.0,
        0.5,
        1,
    ),
    Case(
        "start_half_hidden.npz",
        "A camera that starts with its rack half hidden: the "
        "first answers 2-8 deg off with sigmas of 2-4 deg, within 1.5 deg from 3 s.",
        3.0,
        2.0,
        1,
    ),
    Case(
        "start_half_hidden_2.npz",
        "Another camera starting with its rack half hidden: "
        "first answers 6-8 deg off, within 2 deg from 3 s.",
        3.0,
        2.5,
        1,
    ),
    Case(
        "start_few_seen.npz",
        "A camera whose first frames see few points: within 1 deg from 3 s.",
        3.0,
        1.5,
        1,
    ),
    Case(
        "end_on_hold.npz",
        "A rack held end-on at 83 deg with 2-6 of 10 keypoints out of "
        "sight: four seen points once fitted tightly 33 deg off, and a 30 deg jump was "
        "taken as real.  Now such frames are refused (no rigid rack explains them) or "
        "answered within 2 deg.",
        5.0,
        2.5,
        5,
    ),
    Case(
        "mostly_hidden_further_look.npz",
        "A rack at rest at 66 deg, mostly hidden, out "
        "of sight at 41 s; at 42 s a further look's points fit 11 deg off.  Now that "
        "frame is refused (its misfit), and every answer is within 0.5 deg.",
        5.0,
        0.5,
        5,
    ),
    Case(
        "turn_with_misdetections.npz",
        "A turn with two or three misdetected points in "
        "some frames: at 38.5 s a fit 13 deg off.  Now that frame is refused as too "
        "uncertain, and every answer is within 1.2 deg.",
        5.0,
        1.2,
        2,
    ),
    Case(
        "start_from_guesses.npz",
        "A camera that starts with the rack mostly hidden, "
        "answered from the points called hidden as guesses: the first answers were 10-16 "
        "deg off with sigmas near 5 deg.  Now its guesses are no evidence of their own, "
        "the first answers say +/-5-15 deg (the pipeline revises them once the camera "
        "is known), within 0.5 deg from 5 s.",
        5.0,
        0.5,
        3,
    ),
    Case(
        "look_off_the_turn.npz",
        "A rack turning at 12 deg/s, mostly hidden from 4 s: at "
        "5 s the first look is refused and the mirrored look, one edge on the wrong "
        "rod, fits four points of one face 16 deg off, 7 deg from the last answer.  "
        "Still answered so: the motion term knows steps, not velocities, and four "
        "points fit the wrong pose well (the known failure of this estimator).  Within "
        "0.5 deg from 6 s.",
        6.0,
        0.5,
        2,
        (5.0,),
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.file.removesuffix(".npz") for c in CASES])
def test_a_recorded_run(case: Case):
    answers = replay_recording(DATA / case.file)
    late = [e for t, (e, _) in answers.items() if t >= case.settled_s and e is not None]
    assert late and max(late) <= case.max_err_deg, (case.story, max(late))
    refused = [t for t, (e, _) in answers.items() if e is None]
    assert len(refused) <= case.max_refused, (case.story, refused)
    confident_off = [
        t for t, (e, r) in answers.items() if e is not None and e > 10.0 and r.angle_std_deg < 5.0
    ]
    assert sorted(confident_off) == sorted(case.known_off), (case.story, confident_off)
