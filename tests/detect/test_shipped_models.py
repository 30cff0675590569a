"""The shipped models load and meet their card's figures on its fixed small set.

``weights/card_small_set.json`` holds the figures of the shipped detector on a few frames
of six looks (``benchmarks/card_small_set.py``), ``weights/looks/card_small_set.json`` those
of the pipeline's default, the shipped detector and the all-looks one chosen per camera
(``pipeline.detector_choice``); here they are measured again.  The
tolerances allow for ONNX Runtime's int8 kernels differing between CPUs, not for a model
that changed.  On the looks the detector holds (the card's AP50 >= 0.95) a keypoint moves
by a few hundredths of a pixel and can flip one frame's answer: 0.3 px and one frame in
ten.  On a look where it fails (fog, AP50 0.69) each frame is near a decision and the
figures are a few frames' misses: the card's fog, taken on an Intel Xeon, measured on an
AMD EPYC gave the same AP50 but 12.2 px for 10.1 px and 3 of 10 frames answered 10-12 deg
off for none.  There the keypoint error may move by a quarter and the angle figures,
which then describe the CPU more than the model, are not held to the card.
"""

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

CARD = REPO / "weights" / "card_small_set.json"
#: the card of the pipeline's default: the pair chosen per camera (pipeline.detector_choice)
PAIR_CARD = REPO / "weights" / "looks" / "card_small_set.json"
#: a look the detector holds on (the look benchmark's AP50 target)
HOLDS_AP50 = 0.95


@pytest.mark.parametrize("card_path", [CARD, PAIR_CARD], ids=["pose-and-refiner", "with-looks"])
def test_shipped_models_meet_their_card(card_path):
    from card_small_set import SMALL_SET, small_set_rows
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS, LOOKS_DIR

    card = json.loads(card_path.read_text())
    assert (card["frames"], card["runs"], card["split"]) == SMALL_SET[1:]
    looks = LOOKS_DIR if card.get("looks") else None
    rows = small_set_rows(DEFAULT_WEIGHTS, DEFAULT_REFINER, looks)
    for name, want in card["conditions"].items():
        got = rows[name]
        assert got["ap50"] >= want["ap50"] - 0.05, name
        holds = want["ap50"] >= HOLDS_AP50
        if want["kpt_err_px"] is not None:
            slack = 0.3 if holds else max(0.3, 0.25 * want["kpt_err_px"])
            assert (
                got["kpt_err_px"] is not None and got["kpt_err_px"] <= want["kpt_err_px"] + slack
            ), name
        if holds:
            assert got["refused_in_sight_pct"] <= want["refused_in_sight_pct"] + 10.0, name
            assert got["far_off_pct"] <= want["far_off_pct"] + 10.0, name
