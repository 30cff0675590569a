"""Blender Cycles renders the same state as MuJoCo, with the same labels.

Needs Blender as a module (``pip install bpy==5.0.1 --no-deps``: the README's test
command installs it)."""

import numpy as np
import pytest

bpy = pytest.importorskip(
    "bpy", reason="the Cycles renderer needs pip install bpy==5.0.1 --no-deps"
)

from vibrack.sim.episode import Episode  # noqa: E402
from vibrack.sim.scenario import Scenario  # noqa: E402


def last_frame(renderer: str, look: dict):
    sc = Scenario.model_validate(
        {"seed": 11, "frames": 2, "camera": {"width": 256, "height": 256}, "renderer": renderer,
         "cycles_samples": 4, "look": look}
    )  # fmt: skip
    e = Episode(sc, 0)
    try:
        return list(e.frames(2))[-1]
    finally:
        e.close()


@pytest.mark.parametrize("look", [{}, {"rack_paints": ["orange"], "lights": ["dusk"]}])
def test_a_cycles_frame_and_a_mujoco_frame_of_one_state_carry_the_same_labels(look):
    """Labels come from the state, so they are equal; and the Cycles picture has the rack
    where they say: at each visible keypoint both renderers see the same thing, painted
    frame (red well above blue) or grey rod and mount, and most see paint."""
    mj, cy = last_frame("mujoco", look), last_frame("cycles", look)
    assert np.array_equal(mj.labels.keypoints_2d, cy.labels.keypoints_2d)
    assert np.array_equal(mj.labels.box_xyxy, cy.labels.box_xyxy)
    assert cy.image.shape == mj.image.shape and not np.array_equal(cy.image, mj.image)

    def painted(img, x, y):
        r, c = int(round(y)), int(round(x))
        patch = img[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3].reshape(-1, 3).astype(int)
        return bool(np.max(patch[:, 0] - patch[:, 2]) > 40)

    seen = [(x, y) for x, y, v in cy.labels.keypoints_2d if v == 2]
    mj_paint = [painted(mj.image, x, y) for x, y in seen]
    cy_paint = [painted(cy.image, x, y) for x, y in seen]
    assert len(seen) >= 6
    assert np.mean(np.equal(mj_paint, cy_paint)) >= 0.8, (mj_paint, cy_paint)
    assert sum(cy_paint) >= 4
