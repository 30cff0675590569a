"""The MJCF model: compiles, steps cleanly, renders with the intrinsics we claim."""

import mujoco
import numpy as np
import pytest

from vibrack.sim.camera import camera_pose
from vibrack.sim.episode import Episode
from vibrack.sim.kinematics import Arm
from vibrack.sim.model import build_mjcf, randomise
from vibrack.sim.scenario import Scenario
from vibrack.sim.sensors import rack_angle_eq3_deg, read_sensors


def test_model_compiles_and_steps_without_warnings():
    ep = Episode(Scenario(seed=1), render=False)
    for _ in ep.frames(20):  # 10 s of the cycle: moving, stopping
        pass
    assert all(w.number == 0 for w in ep.data.warning), [w.number for w in ep.data.warning]
    assert np.all(np.isfinite(ep.data.qpos))


@pytest.mark.parametrize("pixel", [(160.0, 160.0), (40.0, 250.0), (290.0, 30.0)])
def test_fovy_intrinsics_match_the_renderer(pixel):
    """A small sphere placed on the ray of a pixel renders with its centroid there."""
    sc = Scenario(
        seed=2,
        camera={"width": 320, "height": 320},
        distractors={"people": 0, "machines": 0, "buckets": 0},
    )
    model = mujoco.MjModel.from_xml_string(build_mjcf(sc, randomise(sc, np.random.default_rng(0))))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pose = camera_pose(model, data, "cab", 320, 320)
    ray = pose.intrinsics.K_inv @ np.array([*pixel, 1.0])
    centre_world = pose.centre + pose.R_wc @ (ray / ray[2] * 2.0)  # 2 m in front
    spec = build_mjcf(sc, randomise(sc, np.random.default_rng(0))).replace(
        "</worldbody>",
        f'<geom name="probe" type="sphere" size="0.012" pos="{centre_world[0]} {centre_world[1]} {centre_world[2]}" rgba="1 0 1 1"/></worldbody>',
    )
    model = mujoco.MjModel.from_xml_string(spec)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.Renderer(model, 320, 320) as r:
        r.enable_segmentation_rendering()
        r.update_scene(data, "cab")
        seg = r.render()
    probe = model.geom("probe").id
    ys, xs = np.nonzero((seg[..., 0] == probe) & (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM))
    assert len(xs) > 10
    assert np.hypot(xs.mean() - pixel[0], ys.mean() - pixel[1]) < 0.5


def test_eq3_without_noise_equals_the_joint_angle():
    sc = Scenario(seed=3)
    model = mujoco.MjModel.from_xml_string(build_mjcf(sc, randomise(sc, np.random.default_rng(0))))
    data = mujoco.MjData(model)
    arm = Arm(sc.machine.boom_m, sc.machine.stick_m)
    for pin, theta in [
        ((6.0, 1.0, 3.0), 37.0),
        ((5.0, -2.5, 2.5), -81.5),
        ((7.5, 0.0, 3.5), 0.0),
        ((6.5, 2.0, 2.8), 89.0),
    ]:
        q = arm.solve(np.array(pin), theta)
        for i, name in enumerate(
            ("swing", "boom_pitch", "stick_pitch", "mount_pitch", "rack_rotate")
        ):
            data.qpos[model.joint(name).qposadr[0]] = q[i]
        mujoco.mj_forward(model, data)
        exact = read_sensors(model, data, 0.0)
        assert abs(exact.rack_angle_deg - theta) < 1e-6
        # and the mount pin is where the inverse kinematics put it
        pin_world = data.site_xpos[model.site("stick_tip").id]
        np.testing.assert_allclose(pin_world, pin, atol=1e-9)


def test_eq3_wraps_into_the_rack_range():
    assert rack_angle_eq3_deg(np.array([0.0, 0.0]), np.array([-1.0, 0.0]), 90.0) == pytest.approx(
        0.0
    )
    assert -90 < rack_angle_eq3_deg(np.array([0.0, 0.0]), np.array([0.0, 1.0]), 90.0) <= 90
