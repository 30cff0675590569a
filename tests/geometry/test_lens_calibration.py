"""The two lens models against OpenCV, and a camera's calibration from chessboard and
ChArUco frames rendered through the simulator's lens (``sim.lens``), as ``vibrack
calibrate-camera`` makes it (``--fisheye`` for the wide model, ``--charuco`` for the
marked board); the solvers undo the lens when given it."""

import json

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
    cols, rows = inner[0] + 1, inner[1] + 1
    px = 40  # texture pixels a square
    tex = np.kron((np.indices((rows + 2, cols + 2)).sum(0) % 2), np.ones((px, px)))
    tex = (255 * (1 - tex)).astype(np.uint8)
    tex[:px, :] = tex[-px:, :] = tex[:, :px] = tex[:, -px:] = 255  # a white margin
    return render_texture(R, t, tex, 2 * px, square_m / px, lens)  # first inner corner at 0


def render_texture(R, t, tex, origin_px, m_per_px, lens):
    """A flat texture at pose (R, t), its pixel (origin_px, origin_px) at the board
    frame's origin and ``m_per_px`` metres a texture pixel, through ``lens``."""
    from vibrack.sim.lens import LensWarp

    warp = LensWarp(INTR, lens, 640, 480)
    # texture pixel (u, v) -> board metres -> render pixels: a homography
    corners_tex = np.array(
        [[0, 0], [tex.shape[1], 0], [tex.shape[1], tex.shape[0]], [0, tex.shape[0]]], float
    )
    board_xy = (corners_tex - origin_px) * m_per_px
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


@pytest.mark.parametrize("seed", [13, 14, 15, 16])
def test_a_charuco_board_counts_where_it_leaves_the_frame(tmp_path, seed):
    """A ChArUco board (OpenCV's, markers in the white squares), half of its views
    reaching out of the frame, where a wide lens bends most: ``--charuco`` uses them,
    a plain chessboard at the same poses loses them.  Measured on these four seeds:
    12-14 views used (7-10 as a chessboard), 0.34-0.42 px RMS (the corners of a
    640 x 480 render located less well than the chessboard's, 0.09-0.15 px), the lens
    undone to 0.12-0.45 px median and 1.0-3.1 px worst over the frame (the chessboard's
    0.02-0.21 and 0.2-1.9 px from its fewer views)."""
    from typer.testing import CliRunner

    from vibrack.cli import app
    from vibrack.geometry.chessboard import CharucoBoard

    square_m, px, inner = 0.06, 60, (7, 5)
    board = CharucoBoard(0.045, "DICT_4X4_50").opencv(inner, square_m)
    tex = board.generateImage((10 * px, 8 * px), marginSize=px)
    (tmp_path / "charuco").mkdir()
    (tmp_path / "plain").mkdir()
    rng = np.random.default_rng(seed)
    for k in range(14):
        R, _ = cv2.Rodrigues(rng.uniform(-0.5, 0.5, 3))
        partial = k % 2 == 1  # a third of the board past the frame's left or right edge
        x = rng.choice([-0.75, 0.35]) if partial else rng.uniform(-0.5, 0.15)
        t = np.array([x, rng.uniform(-0.4, 0.15), rng.uniform(0.55, 0.85)])
        name = f"board_{k:02d}.png"
        marked = render_texture(R, t, tex, px, square_m / px, LENS)
        cv2.imwrite(str(tmp_path / "charuco" / name), marked)
        cv2.imwrite(str(tmp_path / "plain" / name), render_board(R, t, inner, square_m))
    out = tmp_path / "camera.yaml"
    args = ["calibrate-camera", "--board", "7x5", "--square-mm", "60"]
    marker = ["--charuco", "--marker-mm", "45", "--aruco-dict", "DICT_4X4_50"]
    r = CliRunner().invoke(app, [*args, str(tmp_path / "charuco"), *marker, "--out", str(out)])
    assert r.exit_code == 0, r.output
    used = json.loads(r.output.strip().splitlines()[-1])["images_used"]
    assert used >= 12, r.output
    cal = CameraCalibration.from_yaml(out)
    assert cal.rms_px < 0.6
    assert cal.K[0, 0] == pytest.approx(INTR.focal_px, rel=0.02)
    grid = np.stack(np.meshgrid(np.linspace(64, 576, 8), np.linspace(48, 432, 6)), -1).reshape(
        -1, 2
    )
    truth = CameraCalibration(640, 480, INTR.K, LENS).undistort_px(grid)
    err = np.linalg.norm(cal.undistort_px(grid) - truth, axis=1)
    assert np.median(err) < 1.0 and err.max() < 4.0, (np.median(err), err.max())
    plain = CliRunner().invoke(
        app, [*args, str(tmp_path / "plain"), "--out", str(tmp_path / "p.yaml")]
    )
    skipped = [
        f"board_{k:02d}.png" for k in range(14) if f"skipped board_{k:02d}.png" in plain.output
    ]
    partial_lost = sum(int(n[6:8]) % 2 == 1 for n in skipped)
    assert 14 - len(skipped) < used and partial_lost >= 3, plain.output
    missing = CliRunner().invoke(app, [*args, str(tmp_path / "charuco"), "--charuco"])
    assert missing.exit_code != 0 and "--charuco needs --marker-mm" in missing.output
    wrong = [*args, str(tmp_path / "charuco"), *marker[:3], "--aruco-dict", "DICT_9X9"]
    bad = CliRunner().invoke(app, wrong)
    assert bad.exit_code != 0 and "is not OpenCV's" in bad.output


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
