"""A real camera's lens and calibration: what the simulator renders through and what
the solvers undo before the geometry.

Two lens models, both OpenCV's, in normalised coordinates: :class:`Lens`, the
radial-tangential model ``(k1, k2, p1, p2, k3)`` of ``cv2.projectPoints`` and
``cv2.calibrateCamera`` (most cab cameras, up to about 100 degrees across), and
:class:`FisheyeLens`, the equidistant model ``(k1, k2, k3, k4)`` of ``cv2.fisheye``
(wider lenses, whose rays the radial polynomial cannot follow).  Both offer ``distort``,
``undistort``, ``coefficients`` and ``is_pinhole``, so the code after them does not ask
which one it has.
A :class:`CameraCalibration` (``vibrack calibrate-camera`` writes one as YAML; ``estimate``,
``terminal`` and ``angle`` take it with ``--camera``) maps a distorted frame's keypoints to
the pinhole image of the same K, so every solver downstream sees a pinhole camera.

A leaf module (NumPy, OpenCV), beside ``vibrack.camera``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import cv2
import numpy as np

from vibrack.errors import VibrackError


@dataclass(frozen=True)
class Lens:
    """Distortion coefficients in normalised coordinates (OpenCV's order); all zero is a
    pinhole."""

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    model: ClassVar[str] = "radial_tangential"

    @property
    def coefficients(self) -> np.ndarray:
        """(5,) ``[k1, k2, p1, p2, k3]``, as ``cv2`` takes ``distCoeffs``."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @property
    def is_pinhole(self) -> bool:
        return not np.any(self.coefficients)

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Normalised undistorted (n, 2) -> normalised distorted (n, 2)."""
        x, y = np.asarray(xy, float).T
        r2 = x * x + y * y
        radial = 1 + self.k1 * r2 + self.k2 * r2**2 + self.k3 * r2**3
        xd = x * radial + 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
        yd = y * radial + self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
        return np.column_stack([xd, yd])

    def undistort(self, xy_d: np.ndarray) -> np.ndarray:
        """Normalised distorted (n, 2) -> normalised undistorted (n, 2) (OpenCV's
        iterative inverse, refined to 1e-12 by Newton steps on :meth:`distort`)."""
        pts = np.asarray(xy_d, float).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        xy = cv2.undistortPoints(pts, np.eye(3), self.coefficients, criteria=crit)
        xy = xy.reshape(-1, 2)
        for _ in range(3):  # Newton on distort(xy) = xy_d, numerical Jacobian
            err = self.distort(xy) - np.asarray(xy_d, float).reshape(-1, 2)
            h = 1e-7
            jx = (self.distort(xy + [h, 0]) - self.distort(xy)) / h
            jy = (self.distort(xy + [0, h]) - self.distort(xy)) / h
            det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
            ok = np.abs(det) > 1e-12
            dx = np.where(
                ok, (jy[:, 1] * err[:, 0] - jy[:, 0] * err[:, 1]) / np.where(ok, det, 1), 0
            )
            dy = np.where(
                ok, (-jx[:, 1] * err[:, 0] + jx[:, 0] * err[:, 1]) / np.where(ok, det, 1), 0
            )
            xy = xy - np.column_stack([dx, dy])
        return xy


@dataclass(frozen=True)
class FisheyeLens:
    """OpenCV's fisheye model (``cv2.fisheye``): a ray at angle theta from the optical axis
    lands at normalised radius ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6
    + k4 theta^8)``.  With every coefficient zero it is the ideal equidistant lens, not a
    pinhole, so ``is_pinhole`` is always False.  Rays at 90 degrees or more from the axis
    (behind the lens plane) have no pinhole image: :meth:`undistort` gives NaN there."""

    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    k4: float = 0.0

    model: ClassVar[str] = "fisheye"

    @property
    def coefficients(self) -> np.ndarray:
        """(4,) ``[k1, k2, k3, k4]``, as ``cv2.fisheye`` takes ``D``."""
        return np.array([self.k1, self.k2, self.k3, self.k4])

    @property
    def is_pinhole(self) -> bool:
        return False

    def _theta_d(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(theta_d, d theta_d / d theta) of ray angles (rad)."""
        t2 = theta * theta
        k1, k2, k3, k4 = self.coefficients
        poly = 1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
        slope = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        return theta * poly, slope

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Normalised undistorted (n, 2) -> normalised distorted (n, 2)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        r = np.linalg.norm(xy, axis=1)
        theta_d, _ = self._theta_d(np.arctan(r))
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(r > 1e-12, theta_d / np.where(r > 1e-12, r, 1.0), 1.0)
        return xy * scale[:, None]

    def undistort(self, xy_d: np.ndarray) -> np.ndarray:
        """Normalised distorted (n, 2) -> normalised undistorted (n, 2): theta from theta_d
        by Newton's method (the polynomial is monotonic where a real lens is used), then
        radius tan(theta); NaN where theta reaches 90 degrees or the lens folds."""
        xy_d = np.asarray(xy_d, float).reshape(-1, 2)
        rd = np.linalg.norm(xy_d, axis=1)
        theta = np.minimum(rd, 1.5)
        for _ in range(30):
            f, slope = self._theta_d(theta)
            theta = theta - (f - rd) / np.where(np.abs(slope) > 1e-9, slope, 1e-9)
        f, slope = self._theta_d(theta)
        ok = (np.abs(f - rd) < 1e-10) & (slope > 0) & (theta >= 0) & (theta < np.pi / 2 - 1e-6)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(rd > 1e-12, np.tan(theta) / np.where(rd > 1e-12, rd, 1.0), 1.0)
        out = xy_d * scale[:, None]
        out[~ok] = np.nan
        return out


AnyLens = Lens | FisheyeLens


def lens_from(model: str, coefficients: list[float]) -> AnyLens:
    """A lens from its model name and OpenCV coefficients (a camera YAML's fields).

    Raises:
        ValueError: an unknown model or the wrong number of coefficients."""
    if model == Lens.model:
        if len(coefficients) not in (4, 5):
            raise ValueError("a radial_tangential lens needs [k1, k2, p1, p2(, k3)]")
        return Lens(*coefficients)
    if model == FisheyeLens.model:
        if len(coefficients) != 4:
            raise ValueError("a fisheye lens needs [k1, k2, k3, k4]")
        return FisheyeLens(*coefficients)
    raise ValueError(f"lens model {model!r}: give radial_tangential or fisheye")


def project_distorted(
    X_cam: np.ndarray, K: np.ndarray, lens: AnyLens
) -> tuple[np.ndarray, np.ndarray]:
    """(pixels (n, 2), depth (n,)) of camera-frame points (n, 3) m through ``K`` and the
    lens; points behind the camera get NaN pixels."""
    X = np.asarray(X_cam, float)
    z = X[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = X[:, :2] / z[:, None]
    xy[z <= 0] = np.nan
    xd = lens.distort(xy)
    uv = xd * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return uv, z


@dataclass(frozen=True)
class CameraCalibration:
    """A calibrated camera: frame size (px), K (3, 3) px and its lens."""

    width: int
    height: int
    K: np.ndarray
    lens: AnyLens
    rms_px: float | None = None  # the calibration's reprojection error, when measured

    def undistort_px(self, xy: np.ndarray) -> np.ndarray:
        """Pixels (n, 2) of the distorted frame -> the same camera's pinhole pixels (n, 2)
        (NaN stays NaN)."""
        return self._in_normalised(xy, self.lens.undistort)

    def distort_px(self, xy: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`undistort_px`: pinhole pixels (n, 2) -> the distorted
        frame's pixels (n, 2) (NaN stays NaN)."""
        return self._in_normalised(xy, self.lens.distort)

    def _in_normalised(self, xy: np.ndarray, fn) -> np.ndarray:
        """``fn`` (normalised coordinates (n, 2) -> (n, 2)) applied to pixels (n, 2); NaN rows
        stay NaN."""
        xy = np.asarray(xy, float)
        out = np.full_like(xy, np.nan)
        ok = np.all(np.isfinite(xy), axis=1)
        if ok.any():
            K = self.K
            xn = (xy[ok] - [K[0, 2], K[1, 2]]) / [K[0, 0], K[1, 1]]
            out[ok] = fn(xn) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        return out

    def check_size(self, width: int, height: int) -> None:
        """Raises VibrackError (``wrong_calibration``) unless frames are this camera's size."""
        if (width, height) != (self.width, self.height):
            raise VibrackError(
                "wrong_calibration",
                f"frames are {width} x {height} px, the camera calibration is for "
                f"{self.width} x {self.height}: calibrate at the stream's resolution",
            )

    def to_yaml(self, path: Path) -> None:
        import yaml

        data = {"width": self.width, "height": self.height, "K": np.asarray(self.K).tolist(),
                "lens_model": self.lens.model, "distortion": self.lens.coefficients.tolist(),
                "rms_px": self.rms_px}  # fmt: skip
        Path(path).write_text(yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def from_yaml(cls, path: Path) -> CameraCalibration:
        """Read a camera YAML (``vibrack calibrate-camera``'s).

        Raises:
            VibrackError: ``invalid_input`` naming the file and what is wrong."""
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
            K = np.asarray(data["K"], float).reshape(3, 3)
            dist = [float(v) for v in data["distortion"]]
            width, height = int(data["width"]), int(data["height"])
            model = str(data.get("lens_model", Lens.model))
        except OSError as err:
            raise VibrackError("invalid_input", f"camera file {path}: {err.strerror}") from None
        except (yaml.YAMLError, KeyError, TypeError, ValueError) as err:
            raise VibrackError(
                "invalid_input",
                f"camera file {path}: needs width, height, K (3 x 3) and distortion "
                f"[k1, k2, p1, p2(, k3)] ({err.__class__.__name__}); make one with "
                "vibrack calibrate-camera",
            ) from None
        if not np.all(np.isfinite(K)) or K[0, 0] <= 0:
            raise VibrackError("invalid_input", f"camera file {path}: K needs a focal > 0")
        try:
            lens = lens_from(model, dist)
        except ValueError as err:
            raise VibrackError("invalid_input", f"camera file {path}: {err}") from None
        return cls(width, height, K, lens, data.get("rms_px"))
