"""Frame sources: video files, image folders, live streams / cameras, the simulator.

Every source yields :class:`Frame` (BGR image, index, time in seconds) and keeps
``stats``: frames read, corrupt frames skipped, reopenings of a live source.  A
corrupt frame is skipped and counted, never fatal; a live source that stalls or drops
is reopened with exponential backoff until ``max_reopen`` tries fail in a row.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vibrack.errors import VibrackError

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm"}
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp"}
#: consecutive undecodable frames after which a video file counts as ended
MAX_BAD_RUN = 25


class SourceError(VibrackError):
    """A source that cannot be opened."""


@dataclass
class Frame:
    index: int
    t_s: float
    image: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass
class SourceStats:
    frames: int = 0
    corrupt: int = 0
    reopened: int = 0


class VideoFileSource:
    """A video file; t from the container's timestamps (or index / fps)."""

    def __init__(self, path: str | Path, fps: float | None = None):
        self.path = Path(path)
        if not self.path.is_file():
            raise SourceError("invalid_input", f"{self.path}: no such video file")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise SourceError("invalid_input", f"{self.path}: OpenCV cannot open this video")
        self.fps = fps or cap.get(cv2.CAP_PROP_FPS) or 25.0
        cap.release()
        self.stats = SourceStats()
        self.name = self.path.stem

    def __iter__(self) -> Iterator[Frame]:
        cap = cv2.VideoCapture(str(self.path))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        bad_run = 0
        try:
            while True:
                ok, image = cap.read()
                pos = int(cap.get(cv2.CAP_PROP_POS_FRAMES))  # the next frame's index
                if ok and image is not None:
                    bad_run = 0
                    self.stats.frames += 1
                    yield Frame(pos - 1, (pos - 1) / self.fps, image)
                    continue
                # a frame that does not decode inside the file: count it and step over it
                if n and pos < n and bad_run < MAX_BAD_RUN:
                    self.stats.corrupt += 1
                    bad_run += 1
                    cap.set(cv2.CAP_PROP_POS_FRAMES, pos + 1)
                    continue
                break
        finally:
            cap.release()


class ImageFolderSource:
    """Images of a folder in name order at ``fps``; unreadable files are skipped and counted."""

    def __init__(self, path: str | Path, fps: float = 2.0):
        self.path = Path(path)
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceError(
                "invalid_input", f"{self.path}: no images ({', '.join(sorted(IMAGE_SUFFIXES))})"
            )
        self.fps = fps
        self.stats = SourceStats()
        self.name = self.path.name

    def __iter__(self) -> Iterator[Frame]:
        for index, path in enumerate(self.files):
            image = cv2.imread(str(path))
            if image is None:
                self.stats.corrupt += 1
                continue
            self.stats.frames += 1
            yield Frame(index, index / self.fps, image, {"file": path.name})


class StreamSource:
    """A live stream (RTSP / HTTP URL) or camera index through OpenCV, reopened with
    backoff (0.5 s, 1 s, 2 s, ... up to ``max_backoff_s``) when it stalls or drops.

    ``capture_factory`` builds the capture (tests pass a fake that fails mid-stream)."""

    def __init__(
        self,
        url: str | int,
        fps: float | None = None,
        max_reopen: int = 5,
        max_backoff_s: float = 8.0,
        capture_factory=None,
        sleep=time.sleep,
    ):
        self.url = url
        self.fps = fps
        self.max_reopen = max_reopen
        self.max_backoff_s = max_backoff_s
        self.factory = capture_factory or (lambda u: cv2.VideoCapture(u))
        self.sleep = sleep
        self.stats = SourceStats()
        self.name = str(url)

    def __iter__(self) -> Iterator[Frame]:
        failures, index, t0 = 0, 0, time.monotonic()
        cap = self.factory(self.url)
        try:
            while True:
                ok, image = cap.read() if cap is not None and cap.isOpened() else (False, None)
                if ok and image is not None and image.size:
                    failures = 0
                    self.stats.frames += 1
                    t = index / self.fps if self.fps else time.monotonic() - t0
                    yield Frame(index, t, image)
                    index += 1
                    continue
                failures += 1
                if failures > self.max_reopen:
                    return
                if cap is not None:
                    cap.release()
                self.sleep(min(0.5 * 2 ** (failures - 1), self.max_backoff_s))
                cap = self.factory(self.url)
                self.stats.reopened += 1
        finally:
            if cap is not None:
                cap.release()


class SimulatorSource:
    """Frames of a simulated episode; ``meta`` carries its exact ground truth."""

    def __init__(self, scenario, episode: int = 0, frames: int | None = None):
        from vibrack.sim.episode import Episode

        self.scenario = scenario
        self.episode = Episode(scenario, episode)
        self.n = frames or scenario.frames
        self.fps = scenario.fps
        self.stats = SourceStats()
        self.name = self.episode.sequence

    def __iter__(self) -> Iterator[Frame]:
        try:
            for fr in self.episode.frames(self.n):
                self.stats.frames += 1
                yield Frame(
                    fr.index, fr.t_s, cv2.cvtColor(fr.image, cv2.COLOR_RGB2BGR), {"sim": fr}
                )
        finally:
            self.episode.close()


def open_source(spec: str, fps: float | None = None):
    """A source from a command-line spec: a video file, an image folder, a stream URL
    (rtsp://, http(s)://) or a camera index."""
    if spec.isdigit():
        return StreamSource(int(spec), fps)
    if "://" in spec:
        return StreamSource(spec, fps)
    path = Path(spec)
    if path.is_dir():
        return ImageFolderSource(path, fps or 2.0)
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return VideoFileSource(path, fps)
    if not path.exists():
        raise SourceError("invalid_input", f"{spec}: no such file, folder, URL or camera")
    raise SourceError(
        "invalid_input",
        f"{spec}: not a video ({', '.join(sorted(VIDEO_SUFFIXES))}) or image folder",
    )
