"""Frame sources: video files, image folders, a live stream that drops and comes back."""

import cv2
import numpy as np
import pytest

from vibrack.pipeline.sources import (
    ImageFolderSource,
    SourceError,
    StreamSource,
    VideoFileSource,
    open_source,
)


def write_video(path, n=12, fps=4.0, size=(96, 64)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    for i in range(n):
        img = np.full((size[1], size[0], 3), 10 * i, np.uint8)
        w.write(img)
    w.release()


def test_video_file_frames_and_times(tmp_path):
    write_video(tmp_path / "v.mp4")
    src = open_source(str(tmp_path / "v.mp4"))
    frames = list(src)
    assert len(frames) == 12 and src.stats.frames == 12 and src.stats.corrupt == 0
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(12) / 4.0)


def test_image_folder_skips_and_counts_a_corrupt_file(tmp_path):
    for i in range(4):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "f2.png").write_bytes(b"not an image")
    src = ImageFolderSource(tmp_path, fps=2.0)
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 3] and src.stats.corrupt == 1


class FakeCapture:
    """Yields ``good`` frames, then fails; ``script`` is a shared list of frame counts."""

    def __init__(self, good):
        self.good = good

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self.good is not None

    def read(self):
        if self.good:
            self.good -= 1
            return True, np.zeros((4, 4, 3), np.uint8)
        return False, None

    def release(self):
        pass


def test_a_stream_that_fails_mid_way_is_reopened_with_backoff():
    opens = iter([3, 0, 2, None, None, None, None, None, None])
    sleeps = []
    src = StreamSource(
        "rtsp://camera",
        fps=4.0,
        max_reopen=4,
        capture_factory=lambda u: FakeCapture(next(opens)),
        sleep=sleeps.append,
    )
    frames = list(src)
    assert len(frames) == 5  # 3 before the drop, 2 after it came back
    assert src.stats.reopened >= 2
    assert sleeps[:2] == [0.5, 1.0] and max(sleeps) <= 8.0  # exponential backoff, capped


@pytest.mark.parametrize("spec", ["/no/such/file.mp4", "/no/such/dir"])
def test_bad_sources_are_named(spec):
    with pytest.raises(SourceError, match="no such"):
        list(open_source(spec))


def test_missing_video(tmp_path):
    with pytest.raises(SourceError):
        VideoFileSource(tmp_path / "x.mp4")
