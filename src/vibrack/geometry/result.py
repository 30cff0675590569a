"""The angle result record (ARCHITECTURE.md, "Angle result")."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class AngleResult:
    """Rack angle of one observation, or the reason there is none.

    Attributes:
        status: "ok" or "failed".
        angle_deg: rack angle theta in (-90, 90], None when failed.
        reason: failure code (``vp_at_infinity``, ``obtuse_triangle``,
            ``missing_keypoints``, ``coincident_keypoints``, ``inconsistent_keypoints``,
            ``uncertain_angle``, ``invalid_input``, ...).
        message: a human sentence about the failure.
        focal_px, principal_point: the camera used for this frame.
        method: "paper" or "robust".
        angle_std_deg: 1-sigma of the angle: for a sequence the posterior's at the
            keypoint noise estimated from the camera's frames, its camera's uncertainty
            and other likely poses included (large on a camera's first frames, when one
            frame alone barely fixes the mount's heading); for a single frame at 1 px.
        rms_px: RMS keypoint reprojection error of the fitted rack, where fitted.
        vanishing_points: {"A", "B", "C", "F": [x, y, w]} homogeneous, where computed.
        aob_deg: angle between the rays to A and B (90 for orthogonal directions).
        fused_frames: frames fused into this frame's camera (sequences), else 1.
        outlier_keypoints: paper numbers (1-10) of keypoints left out of the fit as
            ones no rigid rack explains (a misdetected point); absent when none.
        fitted_keypoints_px: (10, 2) the fitted rack's keypoints projected into the
            frame (image pixels, through the lens when a calibration is given): where
            the answer says the ten junctions are (pseudo-labels, ``detect.
            pseudo_labels``); not part of the JSON record.
    """

    status: str
    angle_deg: float | None = None
    reason: str | None = None
    message: str | None = None
    focal_px: float | None = None
    principal_point: tuple[float, float] | None = None
    method: str | None = None
    id: Any = None
    sequence: str | None = None
    t: float | None = None
    angle_std_deg: float | None = None
    rms_px: float | None = None
    vanishing_points: dict[str, list[float]] | None = None
    aob_deg: float | None = None
    fused_frames: int | None = None
    outlier_keypoints: list[int] | None = None
    extra: dict = field(default_factory=dict)
    fitted_keypoints_px: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @classmethod
    def failed(cls, reason: str, message: str, **kw) -> AngleResult:
        return cls(status="failed", reason=reason, message=message, **kw)

    def to_record(self) -> dict[str, Any]:
        """JSON-ready dict in the documented field order; absent optional fields omitted."""
        rec: dict[str, Any] = {
            "id": self.id,
            "status": self.status,
            "angle_deg": _f(self.angle_deg),
            "reason": self.reason,
            "focal_px": _f(self.focal_px),
            "principal_point": None
            if self.principal_point is None
            else [float(self.principal_point[0]), float(self.principal_point[1])],
        }
        optional = {
            "message": self.message,
            "method": self.method,
            "sequence": self.sequence,
            "t": self.t,
            "angle_std_deg": _f(self.angle_std_deg),
            "rms_px": _f(self.rms_px),
            "aob_deg": _f(self.aob_deg),
            "fused_frames": self.fused_frames,
            "outlier_keypoints": self.outlier_keypoints,
            "vanishing_points": self.vanishing_points,
        }
        rec.update({k: v for k, v in optional.items() if v is not None})
        rec.update(self.extra)
        return rec


def _f(v: float | None) -> float | None:
    if v is None or not np.isfinite(v):
        return None
    return float(v)
