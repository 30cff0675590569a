"""The shipped models load and meet their card's figures on its fixed small set.

``weights/card_small_set.json`` holds the figures of the shipped detector on a few frames
of six looks (``benchmarks/card_small_set.py``); here they are measured again.  The
tolerances allow for ONNX Runtime's int8 kernels differing between CPUs (a keypoint
moving by a few hundredths of a pixel can flip one frame's answer), not for a model
that changed.
"""

import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

CARD = REPO / "weights" / "card_small_set.json"


def test_shipped_models_meet_their_card():
    from card_small_set import SMALL_SET, small_set_rows
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS

    card = json.loads(CARD.read_text())
    assert (card["frames"], card["runs"], card["split"]) == SMALL_SET[1:]
    rows = small_set_rows(DEFAULT_WEIGHTS, DEFAULT_REFINER)
    for name, want in card["conditions"].items():
        got = rows[name]
        assert got["ap50"] >= want["ap50"] - 0.05, name
        if want["kpt_err_px"] is not None:
            assert (
                got["kpt_err_px"] is not None and got["kpt_err_px"] <= want["kpt_err_px"] + 0.3
            ), name
        assert got["refused_in_sight_pct"] <= want["refused_in_sight_pct"] + 10.0, name
        assert got["far_off_pct"] <= want["far_off_pct"] + 10.0, name
