"""Jumps the rotator cannot make, in a held end-on pose: recorded detections of fresh seed
4170, run 2, to 30 s (``benchmarks/cached_detections.py cache --seed 4170``, float pose
model), a rack at 83 deg with 2-6 of its 10 keypoints out of sight.  Before the two
rules below, 11.0 s was answered 32.8 deg off (four seen points fitted tightly at the
wrong theta, 0.5 s after an answer at 85 deg) and 29.0 and 29.5 s 28.7 and 28.5 deg off
(a jump of 30 deg taken as real because its fit was clean once two points were left
out, and the next frame's mirrored look then agreeing with it).  A fit that neither
the last answer nor the frame's VPs explain is also tried from a bracket of starts (``sequence.BRACKET_DEG``), and 29.0 s then fits 0.2 deg off; the clean-jump
rule is shown on it with the bracket's one start where its fit fell before (-60 deg)."""

from pathlib import Path

import pytest

from vibrack.geometry import frame_gates

from .recorded import replay_recording

DATA = Path(__file__).parent / "data" / "seed4170_run2_to30s.npz"


def replay(monkeypatch=None, few_seen=None, clean_extra=None, bracket=None):
    """{t: (|error| deg or None, reason)} of the recorded frames, the two rules'
    constants and the solver's bracket of starts set as given."""
    if bracket is not None:
        from vibrack.geometry import sequence

        monkeypatch.setattr(sequence, "BRACKET_DEG", bracket)
    if few_seen is not None:
        monkeypatch.setattr(frame_gates, "FEW_SEEN_FOR_JUMP_GATE", few_seen)
    if clean_extra is not None:
        monkeypatch.setattr(frame_gates, "CLEAN_JUMP_MAX_EXTRA_DEG", clean_extra)
    return {t: (e, r.reason) for t, (e, r) in replay_recording(DATA).items()}


def test_end_on_hold_has_no_answer_the_rotator_could_not_reach():
    """Every answer from 5 s on (the camera known) within 3 deg of the truth; 11.0 s is
    refused as ``implausible_jump``, 29.0 s answered within 3 deg (from the bracket)."""
    answers = replay()
    late = {t: a for t, a in answers.items() if t >= 5.0}
    errors = [e for e, _ in late.values() if e is not None]
    assert len(errors) >= len(late) - 3 and max(errors) < 3.0, sorted(errors)[-3:]
    assert answers[11.0] == (None, "implausible_jump")
    assert answers[29.0][0] is not None and answers[29.0][0] < 3.0, answers[29.0]


def test_from_the_old_start_the_jump_at_29_s_is_refused(monkeypatch):
    """With the bracket's one start at -60 deg 29.0 s fits in the wrong minimum, as it
    did before the bracket, and the jump gates refuse it."""
    answers = replay(monkeypatch, bracket=(-60.0,))
    assert answers[29.0] == (None, "implausible_jump")


@pytest.mark.parametrize(
    "rule, off",
    [({"few_seen": 0}, 11.0), ({"clean_extra": float("inf"), "bracket": (-60.0,)}, 29.0)],
)
def test_each_rule_is_needed(monkeypatch, rule, off):
    """Without the few-seen jump gate 11.0 s is answered over 8 deg off; without the
    limit on a clean jump, 29.0 s is (fitted from the old start)."""
    answers = replay(monkeypatch, **rule)
    error, _ = answers[off]
    assert error is not None and error > 8.0, answers[off]
