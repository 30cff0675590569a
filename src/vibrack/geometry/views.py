"""Fusing a view once or twice, not once per frame: a rack at rest is the same view.

The fused solver (``vibrack.geometry.sequence``) adds each answered frame's information
on the shared camera as if its detection errors were new.  A rack at rest, held through
a vibration cycle's 15-25 s, is seen frame after frame with the same detection errors
(the same picture, give or take the vibration), and fused as new evidence each time
they pulled the camera towards that one view and the answers with it.  So a view is
fused at most SAME_VIEW_MAX_FUSED times; its later frames are answered at the camera as
it stands, not fused.  Not before the camera is known (its first frames are what it is
found from, and a camera may start with the rack at rest).

A mixin of :class:`~vibrack.geometry.sequence.SequenceSolver` (it uses ``camera_known``
and keeps ``_view``, ``_view_frames``).
"""

from __future__ import annotations

import numpy as np

from vibrack.angles import wrap_rack_angle_deg
from vibrack.geometry.rack_pose import RackPoseFit

#: once the camera is known, a view (the rack within SAME_VIEW_DEG of theta and
#: SAME_VIEW_M of its origin where the view's first answer had it) is fused at most
#: SAME_VIEW_MAX_FUSED times; later frames of it are answered, not fused.  A rack at rest
#: is seen again with the same detection errors, not new evidence: fused frame after
#: frame, a hold's bias is counted as if it were many independent measurements and the
#: camera drifts toward it (tests/geometry/test_same_view.py).  Fused once per view, a
#: synthetic camera with independent noise was left too weak to find a hidden face's
#: points (test_outliers.py); twice, it does (docs/experiments/solver-rules.md)
SAME_VIEW_DEG = 1.0
SAME_VIEW_M = 0.05
SAME_VIEW_MAX_FUSED = 2


class ViewFusion:
    """Telling a frame of a view already fused enough (see the module text); the state
    (``_view``, the view's first answer, and ``_view_frames``, the answers since within
    it) is set up by ``SequenceSolver.__init__``."""

    def _seen_before(self, fit: RackPoseFit) -> bool:
        """True when this answer's view was fused SAME_VIEW_MAX_FUSED times already: the
        rack stands within SAME_VIEW_DEG of theta and SAME_VIEW_M of its origin where it
        stood at the first answer of that view, the camera being known.  A rack at rest
        is seen again with the same detection errors; fused as new evidence frame after
        frame, they pulled the camera towards that one view (see the constants)."""
        view = self._view
        same = (
            self.camera_known
            and view is not None
            and abs(float(wrap_rack_angle_deg(fit.rack_angle_deg - view.rack_angle_deg)))
            < SAME_VIEW_DEG
            and float(np.linalg.norm(fit.t - view.t)) < SAME_VIEW_M
        )
        if same:
            self._view_frames += 1
        else:
            self._view, self._view_frames = fit, 0
        return self._view_frames >= SAME_VIEW_MAX_FUSED
