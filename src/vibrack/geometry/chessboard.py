"""A camera's K and lens from photos of a calibration board (OpenCV's calibration), as
``vibrack calibrate-camera`` runs it.

Two boards: a plain chessboard, each photo's inner corners found whole
(``cv2.findChessboardCornersSB``, sub-pixel), or a ChArUco board (a chessboard with an
ArUco marker in each white square, ``cv2.aruco.CharucoDetector``), whose corners are
each identified by the markers beside them, so a photo with the board partly out of
the frame or partly covered still counts: its lens's edges are where a wide cab lens
bends most.  Then ``cv2.calibrateCamera`` fits K (square pixels are not forced: a site
camera's are close enough that the fit shows it) and the radial-tangential lens, or
with ``fisheye`` ``cv2.fisheye.calibrate`` and the equidistant lens (skew fixed at
zero). A photo whose board is not found is skipped and reported, not dropped silently;
fewer than ``MIN_VIEWS`` usable photos is an error (the lens is not constrained by
fewer).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vibrack.calibration import CameraCalibration, FisheyeLens, Lens
from vibrack.errors import VibrackError

MIN_VIEWS = 5
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
#: a ChArUco view needs this many identified corners (more than a homography's four,
#: so that a view constrains the lens and not only its own pose)
MIN_CHARUCO_CORNERS = 8


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco board: its marker size (m) and ArUco dictionary (an OpenCV name, e.g.
    ``DICT_5X5_100``); the squares follow from the inner corners given with it."""

    marker_m: float
    dictionary: str = "DICT_5X5_100"

    def opencv(self, inner: tuple[int, int], square_m: float):
        """``cv2.aruco.CharucoBoard`` of (cols + 1) x (rows + 1) squares.

        Raises:
            VibrackError: ``invalid_input`` for an unknown dictionary or a marker not
                smaller than its square."""
        if not hasattr(cv2.aruco, self.dictionary) or not self.dictionary.startswith("DICT_"):
            raise VibrackError(
                "invalid_input",
                f"ArUco dictionary {self.dictionary!r} is not OpenCV's: give a name such as "
                "DICT_4X4_50, DICT_5X5_100 or DICT_6X6_250 (as printed on the board)",
            )
        if not 0 < self.marker_m < square_m:
            raise VibrackError(
                "invalid_input",
                f"marker {1000 * self.marker_m:g} mm: give the marker's side, smaller than "
                f"the square's {1000 * square_m:g} mm",
            )
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((inner[0] + 1, inner[1] + 1), square_m, self.marker_m, d)


def board_points(inner: tuple[int, int], square_m: float) -> np.ndarray:
    """(cols * rows, 3) board-frame corners, metres, row by row (OpenCV's order)."""
    cols, rows = inner
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2)
    return np.column_stack([grid * square_m, np.zeros(len(grid))]).astype(np.float32)


def find_corners(gray: np.ndarray, inner: tuple[int, int]) -> np.ndarray | None:
    found, corners = cv2.findChessboardCornersSB(gray, inner, flags=cv2.CALIB_CB_ACCURACY)
    return corners.reshape(-1, 2) if found else None


def find_charuco_corners(gray: np.ndarray, detector, board) -> tuple | None:
    """(board points (n, 3) m, image points (n, 2) px) of the ChArUco corners found, or
    None with fewer than MIN_CHARUCO_CORNERS."""
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
        return None
    obj = board.getChessboardCorners()[ids.ravel()]
    return obj.astype(np.float32), corners.reshape(-1, 2).astype(np.float32)


def calibrate_from_folder(
    folder: Path,
    inner: tuple[int, int],
    square_m: float,
    fisheye: bool = False,
    charuco: CharucoBoard | None = None,
) -> tuple[CameraCalibration, int, list[tuple[str, str]]]:
    """(calibration, photos used, [(photo, why skipped)]) from a folder of photos of a
    chessboard of ``inner`` corners (cols, rows), or of that ChArUco board.

    Raises:
        VibrackError: ``invalid_input`` for no such folder, photos of several sizes, or
            fewer than MIN_VIEWS boards found."""
    folder = Path(folder)
    if not folder.is_dir():
        raise VibrackError("invalid_input", f"{folder}: no such folder of chessboard photos")
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if charuco is not None:
        board = charuco.opencv(inner, square_m)
        detector = cv2.aruco.CharucoDetector(board)
    obj, img, skipped, size = [], [], [], None
    for p in paths:
        gray = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            skipped.append((p.name, "not an image OpenCV can read"))
            continue
        if size is None:
            size = gray.shape[::-1]
        elif gray.shape[::-1] != size:
            raise VibrackError(
                "invalid_input",
                f"{p.name} is {gray.shape[1]} x {gray.shape[0]} px, the others {size[0]} x "
                f"{size[1]}: calibrate one resolution at a time",
            )
        if charuco is not None:
            found = find_charuco_corners(gray, detector, board)
            if found is None:
                skipped.append((p.name, f"fewer than {MIN_CHARUCO_CORNERS} ChArUco corners found"))
                continue
            obj.append(found[0])
            img.append(found[1])
            continue
        corners = find_corners(gray, inner)
        if corners is None:
            skipped.append((p.name, f"no {inner[0]}x{inner[1]} board found"))
            continue
        obj.append(board_points(inner, square_m))
        img.append(corners.astype(np.float32))
    if len(img) < MIN_VIEWS:
        kind = "ChArUco " if charuco is not None else ""
        hint = (
            "check --board, --marker-mm and --aruco-dict against the printed board"
            if charuco is not None
            else "check --board: inner corners, not squares"
        )
        raise VibrackError(
            "invalid_input",
            f"{len(img)} of {len(paths)} photos in {folder} show a {inner[0]}x{inner[1]} "
            f"{kind}board; need {MIN_VIEWS} or more ({hint})",
        )
    if fisheye:
        rms, K, lens = _fisheye_calibration(obj, img, size)
    else:
        rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, size, None, None)
        d = dist.ravel()
        lens = Lens(*[float(v) for v in (list(d[:5]) + [0.0] * 5)[:5]])
    return CameraCalibration(size[0], size[1], K, lens, float(rms)), len(img), skipped


def _fisheye_calibration(obj: list, img: list, size: tuple[int, int]):
    """(rms px, K (3, 3), FisheyeLens) by ``cv2.fisheye.calibrate``, which wants each view
    as (1, n, 3) / (1, n, 2) float64 arrays.

    Raises:
        VibrackError: ``invalid_input`` when OpenCV's fit does not converge (a board too
            small or too central to constrain the lens)."""
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    try:
        rms, K, D, _, _ = cv2.fisheye.calibrate(
            [o.reshape(1, -1, 3).astype(np.float64) for o in obj],
            [i.reshape(1, -1, 2).astype(np.float64) for i in img],
            size, np.eye(3), np.zeros(4), flags=flags, criteria=crit,
        )  # fmt: skip
    except cv2.error as err:
        raise VibrackError(
            "invalid_input",
            f"the fisheye fit failed ({str(err).strip().splitlines()[-1][:80]}): photograph "
            "the board larger and nearer the frame's edges, or drop --fisheye",
        ) from None
    return float(rms), K, FisheyeLens(*[float(v) for v in D.ravel()[:4]])
