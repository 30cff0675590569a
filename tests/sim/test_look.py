"""The randomised look and the site camera's effects keep the labels exact.

Labels never come from the picture: each keypoint is projected from its 3-D position
through the recorded camera (and lens), so the checks here are that the recorded
camera reproduces them (against OpenCV's own model), that the warped picture puts a
point where its label says, that no photometric effect moves a label, and that a seed
gives the same frames."""

import cv2
import numpy as np
import pytest

from vibrack.calibration import Lens, project_distorted
from vibrack.camera import Intrinsics
from vibrack.sim.episode import Episode
from vibrack.sim.lens import LensWarp
from vibrack.sim.scenario import Scenario, ScenarioError, load_scenario

BARREL = {"distortion_k1": [-0.25, -0.25]}  # a wide cab lens, in normalised coordinates


def frames(scenario, n=3, episode=0):
    e = Episode(scenario, episode)
    try:
        return list(e.frames(n)), e
    finally:
        e.close()


def scenario(**look):
    return Scenario.model_validate(
        {"seed": 5, "frames": 3, "camera": {"width": 320, "height": 320}, "look": look}
    )


def test_labels_are_the_3d_keypoints_through_the_recorded_camera_and_lens():
    """The randomised look with a strong barrel lens: every label in the image is
    ``cv2.projectPoints`` of its camera-frame point with the recorded K and
    coefficients, within 0.05 px."""
    # a field of view the lens can cover without folding (wider ones soften k1: sim.look)
    look = {"camera_effects": BARREL, "fovy_deg": [45, 55], "aspect": ["scenario"]}
    frs, e = frames(scenario(preset="randomised", **look), n=4)
    assert e.look.camera.lens.k1 == -0.25
    checked = 0
    for fr in frs:
        cam = fr.camera
        kp = fr.labels.keypoints_2d
        ref, _ = cv2.projectPoints(
            fr.labels.keypoints_3d_cam, np.zeros(3), np.zeros(3), cam.intrinsics.K,
            cam.lens.coefficients,
        )  # fmt: skip
        seen = kp[:, 2] > 0
        assert np.abs(kp[seen, :2] - ref.reshape(-1, 2)[seen]).max() < 0.05
        checked += int(seen.sum())
        assert fr.image.shape[:2] == (cam.height, cam.width)
    assert checked >= 10


def test_the_warped_picture_puts_a_point_where_its_label_is():
    """A bright spot rendered at a ray's pinhole pixel lands, after the lens warp, on the
    ray's distorted projection (the image and the labels agree)."""
    intr = Intrinsics.from_fovy(320, 240, 70.0)
    lens = Lens(k1=-0.25, k2=0.03, p1=0.001, p2=-0.0008)
    warp = LensWarp(intr, lens, 320, 240)
    r = warp.render_intrinsics
    for ray in ([0.3, -0.2, 1.0], [-0.5, 0.35, 1.0], [0.05, 0.02, 1.0]):
        ray = np.array(ray)
        u_r = ray[:2] / ray[2] * r.focal_px + [r.cx, r.cy]
        yy, xx = np.mgrid[0:240, 0:320]
        blob = np.exp(-((xx - u_r[0]) ** 2 + (yy - u_r[1]) ** 2) / (2 * 2.0**2)).astype(np.float32)
        out = warp.apply(blob)
        w = np.where(out > 0.05, out, 0)
        centroid = np.array([(w * xx).sum(), (w * yy).sum()]) / w.sum()
        expected, _ = project_distorted(ray[None], intr.K, lens)
        assert np.abs(centroid - expected[0]).max() < 0.3, (centroid, expected)


def test_the_lens_model_inverts_itself():
    lens = Lens(k1=-0.3, k2=0.05, p1=0.002, p2=-0.001)
    xy = np.random.default_rng(1).uniform(-0.7, 0.7, (500, 2))
    assert np.abs(lens.undistort(lens.distort(xy)) - xy).max() < 1e-10


EFFECTS = {
    "haze": {"haze_probability": 1.0, "haze_per_m": [0.08, 0.08]},
    "dust": {"haze_probability": 1.0, "haze_per_m": [0.05, 0.05], "dust_probability": 1.0},
    "rain": {"rain_probability": 1.0, "rain_streaks": [10, 10]},
    "defocus": {"defocus_px": [1.5, 1.5]},
    "shake": {"motion_blur_px": [6, 6], "vibration_blur_px": [9, 9]},
    "vignetting": {"vignetting": [0.5, 0.5]},
    "exposure": {"exposure_ev": [-1.0, -1.0]},
    "white_balance": {"white_balance_std": 0.2},
    "noise": {"noise_sigma": [6, 6]},
    "gamma": {"gamma": [2.6, 2.6]},
    "ir_night": {"ir_night_probability": 1.0},
    "hue": {"hue_shift_deg": [90, 90]},
    "jpeg": {"jpeg_quality": [15, 15]},
}


@pytest.fixture(scope="module")
def plain_frames():
    return frames(scenario())[0]


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_each_camera_effect_changes_the_picture_and_no_label(name, plain_frames):
    """One effect on, nothing else: the labels are the plain camera's to the bit, and
    the picture differs from a clean render of the same look."""
    clean, _ = frames(scenario(camera_effects={}, rack_paints=["orange"]))
    frs, _ = frames(scenario(camera_effects=EFFECTS[name], rack_paints=["orange"]))
    for fr, base, c in zip(frs, plain_frames, clean, strict=True):
        assert np.array_equal(fr.labels.keypoints_2d, base.labels.keypoints_2d)
        assert np.array_equal(fr.labels.box_xyxy, base.labels.box_xyxy)
        diff = np.abs(fr.image.astype(int) - c.image.astype(int)).mean()
        assert diff > 0.5, f"{name} changed the picture by only {diff:.2f} levels"
    if name == "ir_night":
        img = frs[0].image
        assert np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 1], img[..., 2])


def test_a_look_is_the_same_under_the_same_seed():
    a, ea = frames(scenario(preset="randomised"), n=2, episode=1)
    b, eb = frames(scenario(preset="randomised"), n=2, episode=1)
    assert ea.look.to_record() == eb.look.to_record()
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.image, y.image)
        assert np.array_equal(x.labels.keypoints_2d, y.labels.keypoints_2d)
    c, ec = frames(scenario(preset="randomised"), n=1, episode=2)
    assert ec.look.to_record() != ea.look.to_record()


def test_the_plain_look_draws_nothing():
    """The plain look leaves the episode as the simulator made it before looks: no look
    drawn, the scenario's camera, the main generator untouched."""
    e = Episode(scenario(), 0, render=False)
    assert e.look is None and e.image_size == (320, 320)
    e.close()


@pytest.mark.parametrize(
    "look, match",
    [
        ({"rack_paints": ["pink"]}, "rack_paints"),
        ({"preset": "cinematic"}, "preset"),
        ({"camera_effects": {"jpeg_quality": [60, 10]}}, "jpeg_quality"),
        ({"fovy_deg": [10, 200]}, "fovy_deg"),
        ({"camera_effects": {"sharpness": 1}}, "sharpness"),
    ],
)
def test_a_bad_look_names_its_field(tmp_path, look, match):
    import yaml

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"look": look}))
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path)
