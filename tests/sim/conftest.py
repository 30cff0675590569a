import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
mujoco = pytest.importorskip("mujoco", reason="the simulator needs MuJoCo: pip install -e '.[sim]'")

from vibrack.sim.scenario import Scenario  # noqa: E402


@pytest.fixture
def small_scenario():
    """A quick scenario: 320 x 320 frames, no randomisation of the camera."""
    return Scenario(seed=5, frames=6, camera={"width": 320, "height": 320})
