"""Site-rate sampling: the frames a camera sampled at the site's rate would keep.

The paper's site samples its camera at 4 frames/s and reports one angle a second; a
video or the simulator gives frames at their own rate, and the pipeline keeps the
first frame at or after each tick so that every source is measured at the same rate.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from vibrack.pipeline.sources import Frame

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
