"""The fused solver's gates: the frames it refuses rather than answer wrong.

A mixin of :class:`~vibrack.geometry.sequence.SequenceSolver` (it uses its state:
``camera``, ``camera_known``, ``last``, ``last_t``, the frame buffer).  Each gate raises
:class:`~vibrack.errors.GeometryDegenerate` with its reason; a refused frame is neither
fused nor answered, and ``vibrack.pipeline`` may try the detector's second look.

* ``missing_keypoints``: too few seen points (MIN_KEYPOINTS_NEW_CAMERA, fewer once the
  camera is known, more again for a further look at a refused frame);
* ``inconsistent_keypoints``: no rigid rack on any camera explains the points (a rack
  hidden behind the machine, its points guessed onto the visible part), or the known
  camera's best fit leaves too much (a misdetection that looks like a rack), or a
  doubtful fit has too few points for the outlier step to check it;
* ``implausible_jump``: a doubtful fit far from the last answer, further than the
  rotator can turn in the time between.

"Doubtful" (``check_rms_px``): a fit that leaves more than the detections usually do;
only those go through the checks, which cost 10-40 ms.
"""

from __future__ import annotations

import numpy as np

from vibrack.angles import wrap_rack_angle_deg
from vibrack.errors import GeometryDegenerate
from vibrack.geometry.outliers import MIN_CUBOID_INLIERS
from vibrack.geometry.rack_pose import RackPoseFit
from vibrack.geometry.robust_method import solve_single_frame
from vibrack.keypoints import RackObservation

# The evidence behind each limit below (the frames that showed the need, the caches
# each was chosen on, the figures before and after) is in
# docs/experiments/solver-rules.md; each rule's frame is a regression test in
# tests/geometry/ whose docstring tells its story.

#: keypoints a frame needs (in all, on the cuboid) while the camera is being found,
#: and once it is known: then a frame is three unknowns (theta and the rack origin's two
#: coordinates in the arm plane), and two cuboid points leave one to check the fit
#: with.  The mount points do not turn with theta: with them and a single cuboid point
#: nothing checks theta (a hidden junction called seen then sets the answer).
MIN_KEYPOINTS_NEW_CAMERA = (4, 3)
MIN_KEYPOINTS_KNOWN_CAMERA = (2, 2)
#: ... and for the detector's further look at a frame whose first look was refused
#: (``vibrack.pipeline.looks``), once the camera is known: four sure points, two on the
#: cuboid.  A further look is a second guess at a frame already found doubtful; three
#: sure points of which one is a mount point fix the arm-plane offset and leave theta to
#: two junctions, which fit tightly at a wrong angle as easily as at the right one.
MIN_KEYPOINTS_FURTHER_LOOK = (4, 2)
#: keypoints that no rigid rack explains: when even the free single-frame fit (own
#: camera) leaves an RMS above this share of the keypoints' extent in the image, the
#: frame is refused (``inconsistent_keypoints``), not fused.  A rack hidden behind the
#: machine's body with its points guessed onto the visible part is the case: measured
#: 0.10-0.12 there, p99 0.041 over ordinary detected frames.
MAX_FREE_RMS_FRACTION = 0.06
#: the same once the camera is known (``sequence.OUTLIER_CHECK_AFTER``), when
#: MAX_ANSWER_RMS_FRACTION and the jump gate also guard: the rack seen end-on (theta ~ 80
#: deg) fits a free camera less tightly (0.062-0.064 measured) and is still answered
#: right.  Not on a camera's first frames, where nothing else guards.
MAX_FREE_RMS_FRACTION_KNOWN_CAMERA = 0.07
#: a fused fit with an RMS above this (pixels) is "doubtful": checked for outliers,
#: against MAX_FREE_RMS_FRACTION and by the jump gate ...
CHECK_RMS_PX = 4.0
#: ... or above CHECK_RMS_FACTOR x the median RMS of the camera's last RECENT_RMS_FRAMES
#: answers, if that is more than CHECK_RMS_MIN_PX: the doubt follows the camera's own
#: detections (fits leave ~0.7-1 px after the fine refiner stage, so a hidden face
#: 4-13 px off can leave 3.9 px), while a fixed 3 px would refuse 2 % of the frames of
#: 2 px-noise synthetic sequences (tests/geometry/test_sequence.py)
CHECK_RMS_FACTOR = 3.0
CHECK_RMS_MIN_PX = 2.0
RECENT_RMS_FRAMES = 30
#: once the camera is known (``sequence.OUTLIER_CHECK_AFTER``), a frame whose best fit
#: still leaves an RMS above this share of the keypoints' extent is refused: measured p99
#: 0.050, max 0.078 over 957 answered held-out frames (shipped detector); 0.15-0.2 on a
#: reacquired rack whose points were half on the wrong rods; end-on frames answered
#: right reach 0.10
MAX_ANSWER_RMS_FRACTION = 0.11
#: a doubtful frame (see CHECK_RMS_PX) whose theta is more than this (deg) from
#: the previous answer, less than JUMP_WINDOW_S earlier, is refused (``implausible_jump``)
#: and not fused: the rotator turns at most ~12 deg/s, and what jumps is a rack hidden on
#: both sides whose points were guessed onto the occluders.
MAX_DOUBTFUL_JUMP_DEG = 8.0
JUMP_WINDOW_S = 0.5
#: after a gap (frames refused or without a rack) the allowance grows at the rotator's
#: top speed with margin, up to JUMP_MEMORY_S after the last answer: 8 deg + 15 deg/s
#: beyond JUMP_WINDOW_S (the simulated rotator turns up to 12.5 deg/s), so a rack that
#: comes back after being hidden is checked against where it can have turned to
MAX_TURN_RATE_DEG_S = 15.0
JUMP_MEMORY_S = 5.0
#: a frame with at most this many seen keypoints goes through the jump gate even when
#: its fit is tight: few points fit tightly at more than one theta (four seen points of
#: a rack end-on can fit below the doubt threshold 30 deg and more from the truth)
FEW_SEEN_FOR_JUMP_GATE = 5
#: a jump answered as real once its far-off points are left out (``clean_after_outliers``)
#: may be at most this much (deg) beyond the allowance
CLEAN_JUMP_MAX_EXTRA_DEG = 12.0
#: an answer from the detector's further look at a frame (its first look refused:
#: ``vibrack.pipeline.looks``) must follow the rack's motion: within this (deg) of the
#: angle the camera's last two answers predict at their rate, when both are less than
#: JUMP_MEMORY_S old.  A mirrored look can put one edge on the wrong rod and fit one face
#: within the jump allowance of the last answer but far from where the rack is turning.
MAX_LOOK_OFF_MOTION_DEG = 8.0
#: ... checked only while the last two answers say the rack is turning at least this
#: fast (deg/s): a rate from two answers 0.5 s apart is known to a few deg/s only (a
#: rack held still reads as turning at 3-5 deg/s)
MIN_TURN_RATE_FOR_LOOK_CHECK_DEG_S = 8.0


class FrameGates:
    """Refusing the frames a fused camera must not answer (see the module text)."""

    @property
    def check_rms_px(self) -> float:
        """The RMS (pixels) above which a fit is doubtful (CHECK_RMS_PX, lowered to
        CHECK_RMS_FACTOR x the recent median when the detections are that good)."""
        if not self._recent_rms:
            return CHECK_RMS_PX
        typical = CHECK_RMS_FACTOR * float(np.median(self._recent_rms))
        return min(CHECK_RMS_PX, max(typical, CHECK_RMS_MIN_PX))

    def _refuse_jump(
        self,
        obs: RackObservation,
        fit: RackPoseFit,
        clean_after_outliers: bool = False,
        basis: str = "a poor fit",
    ) -> None:
        """Raise ``implausible_jump`` for a doubtful frame far from the last answer
        (MAX_DOUBTFUL_JUMP_DEG within JUMP_WINDOW_S, then MAX_TURN_RATE_DEG_S more per
        second up to JUMP_MEMORY_S; frames without times are not checked).

        ``clean_after_outliers`` (the fit left points out and the rest fit as usual) is
        set on the error when the jump is at most CLEAN_JUMP_MAX_EXTRA_DEG beyond the
        allowance: the last answer may be the wrong one (a rack mostly hidden answered
        off, then a clean frame refused as a jump from it:
        tests/geometry/test_end_on_jumps.py).  ``basis``: what the message says the
        answer rests on."""
        if self.last is None or obs.t is None or self.last_t is None:
            return
        dt = obs.t - self.last_t
        if not 0.0 <= dt <= JUMP_MEMORY_S:
            return
        allowed = MAX_DOUBTFUL_JUMP_DEG + MAX_TURN_RATE_DEG_S * max(dt - JUMP_WINDOW_S, 0.0)
        jump = abs(float(wrap_rack_angle_deg(fit.rack_angle_deg - self.last.rack_angle_deg)))
        if jump > allowed:
            err = GeometryDegenerate(
                "implausible_jump",
                f"theta moved {jump:.0f} deg in {dt:.1f} s on {basis} "
                f"(RMS {fit.rms_px:.1f} px): a rack hidden by something in front",
            )
            err.clean_after_outliers = (
                clean_after_outliers and jump <= allowed + CLEAN_JUMP_MAX_EXTRA_DEG
            )
            raise err

    def _refuse_few_seen_jump(self, obs: RackObservation, fit: RackPoseFit) -> None:
        """The jump gate for a frame whose fit is not doubtful but rests on at most
        FEW_SEEN_FOR_JUMP_GATE seen keypoints: few points fit tightly at more than one
        theta (see the constant)."""
        seen = int(obs.visible.sum())
        if self.camera_known and seen <= FEW_SEEN_FOR_JUMP_GATE:
            self._refuse_jump(obs, fit, basis=f"{seen} seen keypoints")

    def _refuse_look_off_motion(self, obs: RackObservation, fit: RackPoseFit) -> None:
        """Raise ``implausible_jump`` for a further look's fit more than
        MAX_LOOK_OFF_MOTION_DEG from the angle the last two answers predict at constant
        rate, while that rate is a clear turn (MIN_TURN_RATE_FOR_LOOK_CHECK_DEG_S; see
        the constants); not checked without two recent answers with times."""
        prev = self.before_last
        if self.last is None or prev is None or obs.t is None or self.last_t is None:
            return
        prev_angle_deg, prev_t = prev
        dt, span = obs.t - self.last_t, self.last_t - prev_t
        if span <= 0.0 or dt < 0.0 or obs.t - prev_t > JUMP_MEMORY_S:
            return
        rate = float(wrap_rack_angle_deg(self.last.rack_angle_deg - prev_angle_deg)) / span
        if abs(rate) < MIN_TURN_RATE_FOR_LOOK_CHECK_DEG_S:
            return
        predicted = self.last.rack_angle_deg + rate * dt
        off = abs(float(wrap_rack_angle_deg(fit.rack_angle_deg - predicted)))
        if off > MAX_LOOK_OFF_MOTION_DEG:
            raise GeometryDegenerate(
                "implausible_jump",
                f"a further look answered {off:.0f} deg from where the rack's motion puts it "
                f"(RMS {fit.rms_px:.1f} px): not taken",
            )

    def _refuse_unexplained(self, obs: RackObservation, fit: RackPoseFit) -> None:
        """Raise ``inconsistent_keypoints`` if the known camera's best fit leaves an RMS
        above MAX_ANSWER_RMS_FRACTION of the keypoints' extent (a rigid rack, but not
        one this camera sees: a misdetection that happens to look like a rack)."""
        extent = _extent_px(obs)
        if fit.rms_px > MAX_ANSWER_RMS_FRACTION * extent:
            raise GeometryDegenerate(
                "inconsistent_keypoints",
                f"the keypoints do not fit the rack at this camera (RMS {fit.rms_px:.1f} px "
                f"over a {extent:.0f} px rack): a misdetected rack",
            )

    def _refuse_too_few(self, obs: RackObservation, further_look: bool = False) -> None:
        """Raise ``missing_keypoints`` for a frame with fewer seen keypoints than
        MIN_KEYPOINTS_NEW_CAMERA, or MIN_KEYPOINTS_KNOWN_CAMERA once the camera is known
        (MIN_KEYPOINTS_FURTHER_LOOK for a further look at a refused frame)."""
        least, on_cuboid = (
            MIN_KEYPOINTS_KNOWN_CAMERA if self.camera_known else MIN_KEYPOINTS_NEW_CAMERA
        )
        if further_look and self.camera_known:
            least, on_cuboid = MIN_KEYPOINTS_FURTHER_LOOK
        vis = obs.visible
        if vis.sum() < least or vis[2:].sum() < on_cuboid:
            need = f"{least} keypoints, {on_cuboid} on the cuboid"
            if least == on_cuboid:
                need = f"{on_cuboid} keypoints on the cuboid"
            raise GeometryDegenerate("missing_keypoints", f"need at least {need}")

    def _refuse_unchecked(self, obs: RackObservation, fit: RackPoseFit) -> None:
        """Raise ``inconsistent_keypoints`` for a doubtful frame at the known camera with
        too few cuboid points for the outlier step to leave one out (it keeps
        ``outliers.MIN_CUBOID_INLIERS``) and no single point whose removal alone cleans
        the fit (``outliers.fit_level_without_one``): its far-off points cannot be told
        from the rest.  Such frames are racks mostly hidden, their hidden points left out
        by the visibility stage: four points, two of them far off, fit at a wrong angle
        as readily as at the right one (docs/experiments/solver-rules.md)."""
        if obs.visible[2:].sum() <= MIN_CUBOID_INLIERS:
            raise GeometryDegenerate(
                "inconsistent_keypoints",
                f"a fit of {int(obs.visible.sum())} keypoints leaving {fit.rms_px:.1f} px "
                "RMS, too few points to tell which are off: a rack mostly hidden",
            )

    def _refuse_inconsistent(self, obs: RackObservation, fit: RackPoseFit | None = None) -> None:
        """Raise ``inconsistent_keypoints`` if no rigid rack, on any camera, explains the
        frame (see MAX_FREE_RMS_FRACTION, and MAX_FREE_RMS_FRACTION_KNOWN_CAMERA once the
        camera is known); a refused first frame leaves no state.

        ``fit``: the frame's fit at the sequence's camera, if there is one.  When it
        already leaves less than the limit the free fit is not run (10-25 ms): with its
        own camera a rack fits at least as well, so it would not refuse the frame."""
        extent = _extent_px(obs)
        limit = MAX_FREE_RMS_FRACTION_KNOWN_CAMERA if self.camera_known else MAX_FREE_RMS_FRACTION
        if fit is not None and fit.rms_px <= limit * extent:
            return
        try:
            free, _ = solve_single_frame(obs, self.dims, self._pp_prior, self.camera.focal_px)
            rms = free.rms_px
        except GeometryDegenerate:
            rms = float("inf")
        if rms > limit * extent:
            if self.frames_fused == 0 and not self.buffer:
                self.R_b0 = None  # the state came from this frame: forget it
            raise GeometryDegenerate(
                "inconsistent_keypoints",
                f"no rigid rack fits these keypoints (RMS {rms:.1f} px over a {extent:.0f} px "
                "rack): a hidden or misdetected rack",
            )


def _extent_px(obs: RackObservation) -> float:
    """The larger side of the visible keypoints' bounding box (pixels)."""
    return float(np.ptp(obs.xy[obs.visible], axis=0).max())
