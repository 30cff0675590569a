"""The rack-angle API: observations in, angle results out, one per observation.

``AngleEstimator(method)`` holds one causal :class:`~vibrack.geometry.estimator.SequenceEstimator`
per camera sequence (robust method), so a caller can feed frames as they arrive;
:func:`estimate_angles` runs it over an iterable.  Failures are results with a
reason, never exceptions.

Methods (a name -> implementation registry, so the pipeline and CLI share names):

* ``robust`` (default): isolated frames by the joint single-frame fit
  (:mod:`~vibrack.geometry.robust_method`); frames with a ``sequence`` key by the
  camera's sliding-window estimate (:mod:`~vibrack.geometry.estimator`).
* ``paper``: Ren et al.'s recipe on each frame alone (:mod:`~vibrack.geometry.paper_method`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import replace

import numpy as np

from vibrack.angles import wrap_rack_angle_deg
from vibrack.camera import project
from vibrack.errors import GeometryDegenerate, VibrackError
from vibrack.geometry.camera import CameraPlacement, Intrinsics
from vibrack.geometry.estimator import FrameAnswer, SequenceEstimator
from vibrack.geometry.homogeneous import VanishingPointFit
from vibrack.geometry.paper_method import solve_paper
from vibrack.geometry.rack_pose import RackPoseFit
from vibrack.geometry.result import AngleResult
from vibrack.geometry.robust_method import fit_rack_vanishing_points, solve_single_frame
from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG, SolverConfig
from vibrack.keypoints import RackObservation
from vibrack.rack import DEFAULT_RACK, RackDimensions

METHODS = ("robust", "paper")


class AngleEstimator:
    """Stateful angle estimation over a stream of observations.

    Args:
        method: "robust" or "paper".
        dims: rack dimensions (the robust method fits them).
        placement: the cab camera's measured offset from the arm plane (robust method,
            sequences only; the paper's recipe has no use for it).
        calibration: the camera's lens (``vibrack.calibration.CameraCalibration``): each
            observation's keypoints are undistorted to the pinhole image of its K before
            any geometry (both methods); None: taken as a pinhole camera.
        config: the sequence estimator's model and limits (``SolverConfig``).
    """

    def __init__(
        self,
        method: str = "robust",
        dims: RackDimensions = DEFAULT_RACK,
        placement: CameraPlacement | None = None,
        calibration=None,
        config: SolverConfig | None = None,
    ):
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
        self.method = method
        self.dims = dims
        self.placement = placement
        self.calibration = calibration
        self.config = config or DEFAULT_SOLVER_CONFIG
        self._sequences: dict[tuple[str, tuple[int, int]], SequenceEstimator] = {}

    def solve(self, obs: RackObservation) -> AngleResult:
        """The angle of one observation (frames of a sequence must come in time order)."""
        try:
            obs = self._undistorted(obs)
        except VibrackError as err:  # wrong_calibration: frames of another camera
            result = AngleResult.failed(err.reason, str(err), method=self.method)
        else:
            result = self._solve_method(obs)
            self._to_frame(result)
        result.id, result.sequence, result.t = obs.id, obs.sequence, obs.t
        return result

    def _to_frame(self, result: AngleResult) -> None:
        """The fitted keypoints back through the lens (they were fitted undone)."""
        if self.calibration is not None and result.fitted_keypoints_px is not None:
            result.fitted_keypoints_px = self.calibration.distort_px(result.fitted_keypoints_px)

    def _undistorted(self, obs: RackObservation) -> RackObservation:
        """The observation as a pinhole camera would see it (the lens undone), when a
        calibration is given."""
        if self.calibration is None:
            return obs
        self.calibration.check_size(*obs.image_size)
        return replace(obs, xy=self.calibration.undistort_px(obs.xy))

    def _solve_method(self, obs: RackObservation) -> AngleResult:
        if self.method == "paper":
            return solve_paper(obs)
        try:
            return self._solve_robust(obs)
        except GeometryDegenerate as err:
            return AngleResult.failed(err.reason, str(err), method="robust")

    def _solve_robust(self, obs: RackObservation) -> AngleResult:
        if obs.sequence is None:
            fit, vps = solve_single_frame(obs, self.dims)
            cam = Intrinsics(fit.focal_px, *_pp(obs))
            return _result(fit, vps, cam, fused_frames=1, dims=self.dims)
        # A sequence is one camera: a change of image size is another camera.
        key = (obs.sequence, tuple(obs.image_size))
        solver = self._sequences.get(key)
        if solver is None:
            solver = SequenceEstimator(self.dims, self.placement, self.config)
            self._sequences[key] = solver
        fit = solver.step(obs)
        vps = fit_rack_vanishing_points(obs)
        return _result(fit, vps, solver.camera, fused_frames=solver.frames_fused, dims=self.dims)

    # ------------------------------------------------- a camera's start-up frames
    def _solvers_of(self, sequence: str | None) -> list[SequenceEstimator]:
        return [s for (seq, _), s in self._sequences.items() if seq == sequence]

    def camera_known(self, sequence: str | None) -> bool:
        """True once ``sequence``'s camera is known (``SequenceEstimator.camera_known``);
        False before its first frame, and always for the paper's recipe and single
        frames."""
        return any(s.camera_known for s in self._solvers_of(sequence))

    def start_up_pending(self, sequence: str | None) -> bool:
        """True while frames of ``sequence`` answered before its camera was known wait
        to be answered again (never for the paper's recipe)."""
        return any(s.start_up_pending for s in self._solvers_of(sequence))

    def start_up_revisions(self, sequence: str | None) -> list[AngleResult]:
        """The new answers of ``sequence``'s start-up frames once its camera is known
        (each with the observation's id and t, ``extra["start_up"] = "revised"``), or
        an empty list; each frame is answered again once."""
        out = []
        for solver in self._solvers_of(sequence):
            for obs, fit in solver.start_up_revisions():
                if isinstance(fit, GeometryDegenerate):
                    r = AngleResult.failed(fit.reason, str(fit), method="robust")
                else:
                    vps = fit_rack_vanishing_points(obs)
                    r = _result(
                        fit, vps, solver.camera, fused_frames=solver.frames_fused, dims=self.dims
                    )
                    self._to_frame(r)
                r.id, r.sequence, r.t = obs.id, obs.sequence, obs.t
                r.extra["start_up"] = "revised"
                out.append(r)
        return out

    def drop_start_up(self, sequence: str | None) -> None:
        """Let ``sequence``'s start-up frames keep their first answers."""
        for solver in self._solvers_of(sequence):
            solver.drop_start_up()


def estimate_angles(
    observations: Iterable[RackObservation | VibrackError],
    method: str = "robust",
    dims: RackDimensions = DEFAULT_RACK,
    calibration=None,
    config: SolverConfig | None = None,
) -> Iterator[AngleResult]:
    """One result per item, in order; an item that is already an error (a line that
    did not parse) comes out as a failed result with its reason; ``calibration``,
    ``config``: see :class:`AngleEstimator`."""
    estimator = AngleEstimator(method, dims, calibration=calibration, config=config)
    for item in observations:
        if isinstance(item, VibrackError):
            yield AngleResult.failed(item.reason, str(item), method=method)
        else:
            yield estimator.solve(item)


def _pp(obs: RackObservation) -> tuple[float, float]:
    W, H = obs.image_size
    return (W / 2 - 0.5, H / 2 - 0.5)


def _result(
    fit: RackPoseFit | FrameAnswer,
    vps: dict[str, VanishingPointFit],
    cam: Intrinsics,
    fused_frames: int,
    dims: RackDimensions = DEFAULT_RACK,
):
    """AngleResult from a single-frame fit or a sequence's answer; AOB measured with the
    camera used (for a sequence, one not fitted to this frame alone); the fitted
    keypoints projected with that camera (pinhole pixels)."""
    aob = None
    if "A" in vps and "B" in vps:
        a, b = cam.K_inv @ vps["A"].point, cam.K_inv @ vps["B"].point
        c = abs(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
        aob = float(np.rad2deg(np.arccos(np.clip(c, 0.0, 1.0))))
    return AngleResult(
        status="ok",
        angle_deg=float(wrap_rack_angle_deg(fit.rack_angle_deg)),
        focal_px=cam.focal_px,
        principal_point=cam.principal_point,
        method="robust",
        angle_std_deg=fit.angle_std_deg,
        rms_px=fit.rms_px,
        vanishing_points={k: v.point.tolist() for k, v in vps.items()},
        aob_deg=aob,
        fused_frames=fused_frames,
        outlier_keypoints=[i + 1 for i in fit.outliers] or None,
        fitted_keypoints_px=project(
            dims.keypoints_rack(fit.rack_angle_deg) @ fit.R.T + fit.t, cam.K
        ),
    )
