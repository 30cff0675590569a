"""The two lens models against OpenCV, and a camera's calibration from chessboard frames
rendered through the simulator's lens (``sim.lens``), as ``vibrack calibrate-camera``
makes it (``--fisheye`` for the wide model); the solvers undo the lens when given it."""

import cv2
import numpy as np
import pytest

from vibrack.calibration import CameraCalibration, FisheyeLens, Lens
from vibrack.camera import Intrinsics
from vibrack.errors import VibrackError

LENS = Lens(k1=-0.25, k2=0.04, p1=0.0008, p2=-0.0006)
FISHEYE = FisheyeLens(k1=0.04, k2=-0.015, k3=0.003, k4=-0.0005)
INTR = Intrinsics.from_fovy(640, 480, 60.0)


def test_distortion_round_trips_agree_with_opencv():
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(-2, 2, (300, 2)), rng.uniform(4, 8, 300)])
    ref, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), INTR.K, LENS.coefficients)
    ref = ref.reshape(-1, 2)
    xy = LENS.distort(X[:, :2] / X[:, 2:])
    ours = xy * INTR.focal_px + [INTR.cx, INTR.cy]
    assert np.abs(ours - ref).max() < 1e-9
    cal = CameraCalibration(640, 480, INTR.K, LENS)
    pinhole = X[:, :2] / X[:, 2:] * INTR.focal_px + [INTR.cx, INTR.cy]
    assert np.abs(cal.undistort_px(ref) - pinhole).max() < 1e-6
    cv_und = cv2.undistortPoints(ref.reshape(-1, 1, 2), INTR.K, LENS.coefficients, P=INTR.K)
    assert np.abs(cv_und.reshape(-1, 2) - pinhole).max() < 0.01  # OpenCV's 5 iterations


def test_fisheye_round_trips_agree_with_opencv():
    """Rays up to ~76 degrees off the axis, against cv2.fisheye's projection and inverse."""
    rng = np.random.default_rng(4)
    X = np.column_stack([rng.uniform(-2, 2, (300, 2)), rng.uniform(0.7, 8, 300)])
    ref, _ = cv2.fisheye.projectPoints(
        X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), INTR.K, FISHEYE.coefficients
    )
    ref = ref.reshape(-1, 2)
    ours = FISHEYE.distort(X[:, :2] / X[:, 2:]) * INTR.focal_px + [INTR.cx, INTR.cy]
    assert np.abs(ours - ref).max() < 1e-9
    cal = CameraCalibration(640, 480, INTR.K, FISHEYE)
    pinhole = X[:, :2] / X[:, 2:] * INTR.focal_px + [INTR.cx, INTR.cy]
    assert np.abs(cal.undistort_px(ref) - pinhole).max() < 1e-6
    assert np.abs(cal.distort_px(pinhole) - ref).max() < 1e-9
    cv_und = cv2.fisheye.undistortPoints(
        ref.reshape(-1, 1, 2), INTR.K, FISHEYE.coefficients, P=INTR.K
    )
    assert np.abs(cv_und.reshape(-1, 2) - pinhole).max() < 1e-6
    # beyond 90 degrees there is no pinhole image: NaN, not a point on the wrong side
    assert np.isnan(FISHEYE.undistort(np.array([[2.0, 0.0]]))).all()
    assert not FisheyeLens().is_pinhole  # all-zero is the equidistant lens


def test_a_fisheye_camera_file_round_trips(tmp_path):
    path = tmp_path / "fisheye.yaml"
    CameraCalibration(640, 480, INTR.K, FISHEYE, 0.3).to_yaml(path)
    back = CameraCalibration.from_yaml(path)
    assert isinstance(back.lens, FisheyeLens) and back.lens == FISHEYE
    bad = tmp_path / "bad.yaml"
    bad.write_text(path.read_text().replace("lens_model: fisheye", "lens_model: pinhole"))
    with pytest.raises(VibrackError, match="give radial_tangential or fisheye"):
        CameraCalibration.from_yaml(bad)
    bad.write_text(path.read_text().replace("- -0.0005\n", ""))
    with pytest.raises(VibrackError, match=r"fisheye lens needs \[k1, k2, k3, k4\]"):
        CameraCalibration.from_yaml(bad)


def render_board(R, t, inner=(9, 6), square_m=0.04, lens=LENS):
    """A chessboard at pose (R, t) in the camera frame, rendered as a pinhole of the
    simulator's lens render and warped through the lens (``sim.lens.LensWarp``)."""
    from vibrack.sim.lens import LensWarp

    warp = LensWarp(INTR, lens, 640, 480)
    cols, rows = inner[0] + 1, inner[1] + 1
    px = 40  # texture pixels a square
    tex = np.kron((np.indices((rows + 2, cols + 2)).sum(0) % 2), np.ones((px, px)))
    tex = (255 * (1 - tex)).astype(np.uint8)
    tex[:px, :] = tex[-px:, :] = tex[:, :px] = tex[:, -px:] = 255  # a white margin
    # texture pixel (u, v) -> board metres -> render pixels: a homography
    s = square_m / px
    corners_tex = np.array(
        [[0, 0], [tex.shape[1], 0], [tex.shape[1], tex.shape[0]], [0, tex.shape[0]]], float
    )
    board_xy = (corners_tex - px * 2) * s  # the first inner corner at the origin
    pts = np.column_stack([board_xy, np.zeros(4)]) @ R.T + t
    r = warp.render_intrinsics
    img_pts = pts[:, :2] / pts[:, 2:] * r.focal_px + [r.cx, r.cy]
    H = cv2.getPerspectiveTransform(corners_tex.astype(np.float32), img_pts.astype(np.float32))
    pinhole = cv2.warpPerspective(tex, H, (640, 480), flags=cv2.INTER_AREA, borderValue=128)
    return warp.apply(pinhole)


def test_calibrate_camera_recovers_the_lens_from_rendered_boards(tmp_path):
    from typer.testing import CliRunner

    from vibrack.cli import app

    rng = np.random.default_rng(11)
    for k in range(14):  # boards all over the frame, corners included, as a user is told
        rvec = rng.uniform(-0.5, 0.5, 3)
        R, _ = cv2.Rodrigues(rvec)
        t = np.array([rng.uniform(-0.5, 0.15), rng.uniform(-0.4, 0.15), rng.uniform(0.55, 0.85)])
        cv2.imwrite(str(tmp_path / f"board_{k:02d}.png"), render_board(R, t))
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((480, 640), 128, np.uint8))
    out = tmp_path / "camera.yaml"
    r = CliRunner().invoke(app, ["calibrate-camera", str(tmp_path), "--board", "9x6",
                                 "--square-mm", "40", "--out", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "skipped blank.png" in r.output
    cal = CameraCalibration.from_yaml(out)
    assert cal.rms_px < 0.5
    assert cal.K[0, 0] == pytest.approx(INTR.focal_px, rel=0.02)
    assert cal.lens.k1 == pytest.approx(LENS.k1, abs=0.03)
    # what matters: the calibration undoes the lens where the boards were, to about a px
    grid = np.stack(np.meshgrid(np.linspace(64, 576, 8), np.linspace(48, 432, 6)), -1).reshape(
        -1, 2
    )
    truth = CameraCalibration(640, 480, INTR.K, LENS).undistort_px(grid)
    assert np.abs(cal.undistort_px(grid) - truth).max() < 1.5


def test_calibrate_camera_fits_a_fisheye_lens(tmp_path):
    """The same boards through a fisheye lens, fitted with ``--fisheye``: the camera
    YAML names the model and undoes the lens where the boards were, to about a pixel."""
    from typer.testing import CliRunner

    from vibrack.cli import app

    rng = np.random.default_rng(12)
    for k in range(14):
        R, _ = cv2.Rodrigues(rng.uniform(-0.5, 0.5, 3))
        t = np.array([rng.uniform(-0.5, 0.15), rng.uniform(-0.4, 0.15), rng.uniform(0.55, 0.85)])
        cv2.imwrite(str(tmp_path / f"board_{k:02d}.png"), render_board(R, t, lens=FISHEYE))
    out = tmp_path / "camera.yaml"
    r = CliRunner().invoke(app, ["calibrate-camera", str(tmp_path), "--board", "9x6",
                                 "--square-mm", "40", "--fisheye", "--out", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert '"lens_model": "fisheye"' in r.output
    cal = CameraCalibration.from_yaml(out)
    assert isinstance(cal.lens, FisheyeLens)
    assert cal.rms_px < 0.5
    assert cal.K[0, 0] == pytest.approx(INTR.focal_px, rel=0.02)
    grid = np.stack(np.meshgrid(np.linspace(64, 576, 8), np.linspace(48, 432, 6)), -1).reshape(
        -1, 2
    )
    truth = CameraCalibration(640, 480, INTR.K, FISHEYE).undistort_px(grid)
    assert np.abs(cal.undistort_px(grid) - truth).max() < 1.5


def test_a_bad_camera_file_is_one_clear_error(tmp_path):
    bad = tmp_path / "c.yaml"
    bad.write_text("width: 640\nK: [1, 2]\n")
    with pytest.raises(VibrackError, match="needs width, height, K"):
        CameraCalibration.from_yaml(bad)
    cal = CameraCalibration(640, 480, INTR.K, LENS)
    with pytest.raises(VibrackError, match="calibrate at the stream's resolution"):
        cal.check_size(1280, 720)


def test_the_solvers_undo_a_given_lens():
    """Exact keypoints of a simulated wide lens (k1 = -0.25): with its calibration the
    answers are the pinhole camera's (the same episode with no lens), without it worse."""
    pytest.importorskip("mujoco", reason="the simulator needs MuJoCo: pip install -e '.[sim]'")
    from vibrack.evaluate.looks import condition_calibration, condition_scenario
    from vibrack.evaluate.run import evaluate_runs
    from vibrack.pipeline import oracle_keypoints
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import Scenario

    sc = condition_scenario("lens_distortion", frames=16)
    data = sc.model_dump(mode="json")
    data["look"]["camera_effects"]["distortion_k1"] = [0.0, 0.0]
    pinhole = Scenario.model_validate(data)
    errs = {}
    for name, scenario, cal in (("pinhole", pinhole, None), ("without", sc, None),
                                ("with", sc, condition_calibration(sc, 1))):  # fmt: skip
        res = evaluate_runs(scenario, 1, oracle_keypoints, calibration=cal,
                            placement=installed_camera_placement(scenario))  # fmt: skip
        e = [abs(f.robust_deg - f.truth_deg) for f in res.frames if f.robust_deg is not None]
        errs[name] = (float(np.mean(e)), len(e))
    assert errs["with"][1] == errs["pinhole"][1] == 16, errs
    assert abs(errs["with"][0] - errs["pinhole"][0]) < 0.05, errs
    assert errs["without"][0] > errs["with"][0] + 0.1, errs
