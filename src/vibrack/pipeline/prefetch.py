"""Detection a frame ahead: each frame's detection runs while the caller solves the last.

The detector (ONNX Runtime, which lets go of Python's lock while it runs) and the fused
solver (NumPy on small arrays, which mostly holds it) take turns on a frame: alone,
each leaves a core idle part of the time.  ``detected_ahead`` runs each frame's
detection in a worker thread while the caller handles the frame before it, so the two
overlap.  With the shipped detector the worker runs its first stage only, the pose
model (``looks.DetectorKeypoints.locate``: the stage the track depends on), and the
caller refines the keypoints (``finish``) and solves: about even halves of a frame's
work (docs/experiments/run-time-modes.md).  The frames are still located one at a
time and in order, so the track (and with it every crop) is what it would be without
the worker; a refused frame's further looks use the track as its own detection left it
(``looks.DetectorKeypoints`` keeps it in ``Frame.meta``), so the estimates are the same
as frame by frame (tests/test_pipeline_ahead.py).  Sources are read in the caller's
thread: a camera or the simulator's renderer stays in the thread that opened it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor

from vibrack.pipeline.sources import Frame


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
