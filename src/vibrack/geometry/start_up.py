"""A camera's first answers, given again once the camera is known.

While a sequence's camera is still being found (``SequenceSolver.camera_known`` is
False: fewer than ``sequence.OUTLIER_CHECK_AFTER`` frames buffered) each frame is
answered with the camera as the frames so far have it, and a frame cannot be told apart
from a poor camera, so its far-off keypoints cannot be left out.  A camera that starts
with the rack half hidden (the rack at its home pose behind its own rods, a passer-by
in front) is found from frames whose hidden junctions are 5-23 px off, and those frames
are answered 5-15 deg off (tests/test_start_up_hold.py).  Once eight frames have been
fused the camera is good enough:
the same frames answered again at it, far-off points left out as for any later frame,
come out 0.1-1.4 deg off.

So the solver keeps the observations it answered while the camera was unknown, and
once the camera is known it answers each again (``start_up_revisions``): the same
local fit, the outlier check and the known-camera gate (``inconsistent_keypoints``)
as a later frame gets, without fusing the frame a second time.  A caller that can wait
(``vibrack.pipeline.StartUpHold``: a camera's first 2 s at 4 fps, 4 s at 2 fps) holds
those frames and gives the revised answers; a live caller keeps the first ones.

A camera's first frame may have too few sure points to find a camera from (the mount
points and two vanishing-point groups are needed), and is then solved with the points
the visibility stage called hidden taken as guesses (``vibrack.pipeline.looks``).  Its revision
leaves those out again: it is answered from its sure points, as a later frame would be,
and from the guesses only where ``vibrack.pipeline.looks``' last resort would take them (the sure
points refused as ``inconsistent_keypoints``, at most ``outliers.MAX_OUTLIERS``
guessed): a first frame with three sure points, one of them far off, and seven guessed
is refused rather than revised from the same guesses (tests/geometry/test_start_up.py).

A mixin of :class:`~vibrack.geometry.sequence.SequenceSolver` (it uses ``camera_known``,
``_solve_local``, the outlier refit and the gates).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.outliers import MAX_OUTLIERS
from vibrack.geometry.rack_pose import RackPoseFit
from vibrack.keypoints import RackObservation

#: at most this many start-up observations are kept (the camera is known after
#: ``sequence.OUTLIER_CHECK_AFTER`` buffered frames; refused frames are not kept, but
#: frames fitted too poorly to buffer are)
MAX_START_UP_FRAMES = 64


class StartUpRevisions:
    """Keeping the frames answered before the camera was known, and answering them again."""

    def _keep_start_up(self, obs: RackObservation) -> None:
        """Remember ``obs``, answered while the camera was not known (bounded)."""
        if len(self._start_up) < MAX_START_UP_FRAMES:
            self._start_up.append(obs)

    @property
    def start_up_pending(self) -> bool:
        """True while frames answered before the camera was known wait for revision."""
        return bool(self._start_up)

    def drop_start_up(self) -> None:
        """Forget the kept start-up frames (their first answers stand)."""
        self._start_up = []

    def start_up_revisions(self) -> list[tuple[RackObservation, RackPoseFit | GeometryDegenerate]]:
        """Once the camera is known: each kept start-up observation with its new fit
        (theta deg, ``angle_std_deg`` with the camera's uncertainty, ``outliers``
        0-based), or the GeometryDegenerate that the known camera's gate raises for it;
        the kept frames are then forgotten.  Before that: an empty list."""
        if not self.camera_known or not self._start_up:
            return []
        kept, self._start_up = self._start_up, []
        out: list[tuple[RackObservation, RackPoseFit | GeometryDegenerate]] = []
        for obs in kept:
            try:
                out.append((obs, self._answer_at_known_camera(obs)))
            except GeometryDegenerate as err:
                out.append((obs, err))
        return out

    def _answer_at_known_camera(self, obs: RackObservation) -> RackPoseFit:
        """``step``'s answer for a frame seen when the camera is known, without fusing it
        (it was fused when it came) and without the jump gate (its neighbours are being
        answered again too).  A frame the camera was found with guessed points
        (``RackObservation.guessed``) is answered as a later frame would be: from its
        sure points, and from the guesses only as ``vibrack.pipeline.looks``' last resort (the
        sure points refused as ``inconsistent_keypoints``, at most MAX_OUTLIERS
        guessed); see the module text.

        Raises:
            GeometryDegenerate: the known camera's gates refuse the frame.
        """
        if obs.guessed is None or not obs.guessed.any():
            return self._answer_from(obs)
        sure = replace(obs, confidence=np.where(obs.guessed, 0.0, obs.confidence), guessed=None)
        try:
            self._refuse_too_few(sure)
            return self._answer_from(sure)
        except GeometryDegenerate as err:
            if err.reason != "inconsistent_keypoints" or obs.guessed.sum() > MAX_OUTLIERS:
                raise
        return self._answer_from(obs)

    def _answer_from(self, obs: RackObservation) -> RackPoseFit:
        """The known camera's answer for ``obs`` (see ``_answer_at_known_camera``)."""
        fit = self._solve_local(obs)
        dropped: tuple[int, ...] = ()
        if fit.rms_px > self.check_rms_px:
            obs, fit, dropped = self._without_outliers(obs, fit)
            if not dropped:
                # as ``step``: too few cuboid points to tell which are off
                self._refuse_unchecked(obs, fit)
            self._refuse_unexplained(obs, fit)
        std = self.angle_std_with_camera_deg(obs, fit)
        return replace(fit, outliers=dropped, angle_std_deg=std)
