"""Frames for the pipeline: sampled at the site rate, and detected a frame ahead.

The detector (ONNX Runtime, which lets go of Python's lock while it runs) and the fused
solver (NumPy on small arrays, which mostly holds it) take turns on a frame: alone,
each leaves a core idle part of the time.  ``detected_ahead`` runs each frame's
detection in a worker thread while the caller handles the frame before it, so the two
overlap.  With the shipped detector the worker runs its first stage only, the pose
model (``looks.DetectorKeypoints.locate``: the stage the track depends on), and the
caller refines the keypoints (``finish``) and solves: about even halves of a frame's
work, where the whole detection in the worker left the caller idle half the time
(stop 26; README, Pipeline: Run-time modes).  The frames are still located one at a
time and in order, so the track (and with it every crop) is what it would be without
the worker; a refused frame's further looks use the track as its own detection left it
(``looks.DetectorKeypoints`` keeps it in ``Frame.meta``), so the estimates are the same
as frame by frame (tests/test_pipeline_ahead.py).  Sources are read in the caller's
thread: a camera or the simulator's renderer stays in the thread that opened it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from vibrack.sources import Frame

#: a tolerance (s) on frame times against the site rate's ticks
TICK_TOLERANCE_S = 1e-9


def at_site_rate(frames: Iterable[Frame], site_fps: float | None) -> Iterator[Frame]:
    """The frames a camera sampled at ``site_fps`` would keep: the first frame at or after
    each tick k / site_fps (all frames when ``site_fps`` is None or 0)."""
    next_tick = None
    for frame in frames:
        if site_fps:
            if next_tick is None:
                next_tick = np.ceil(frame.t_s * site_fps - TICK_TOLERANCE_S) / site_fps
            if frame.t_s + TICK_TOLERANCE_S < next_tick:
                continue
            while next_tick <= frame.t_s + TICK_TOLERANCE_S:
                next_tick += 1.0 / site_fps
        yield frame


def detected_ahead(
    frames: Iterable[Frame], detect: Callable[[Frame], tuple]
) -> Iterator[tuple[Frame, tuple]]:
    """(frame, ``detect(frame)``) in frame order, each frame's detection run in a worker
    thread while the caller handles the previous pair.

    An exception of ``detect`` is raised here, at its frame; one of the source is raised
    when the source raises it, after the frame before it was handed over.  Stopping
    early (``close``, or an exception in the caller) waits for the detection in flight
    and leaves no thread behind."""
    source = iter(frames)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="vibrack-detect") as worker:
        pending = None  # (frame, future of its detection)
        try:
            while True:
                try:
                    frame = next(source)
                except StopIteration:
                    break
                except BaseException:
                    # the source failed: the frame already read is handed over first,
                    # as it would have been frame by frame
                    if pending is not None:
                        last, pending = pending, None
                        yield last[0], last[1].result()
                    raise
                ahead = (frame, worker.submit(detect, frame))
                if pending is not None:
                    yield pending[0], pending[1].result()
                pending = ahead
            if pending is not None:
                last, pending = pending, None
                yield last[0], last[1].result()
        finally:
            if pending is not None:
                pending[1].cancel()
