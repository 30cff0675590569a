"""The pipeline through the shipped detector on rendered frames made hard on purpose:
two racks in view (the closest is kept, the count reported), a rack half out of the
picture (an answer with a reason, never a crash or a silent wrong-count), no rack."""

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("onnxruntime")

from vibrack.detect.runtime import DEFAULT_WEIGHTS  # noqa: E402
from vibrack.pipeline import AnglePipeline, detector_keypoints  # noqa: E402
from vibrack.pipeline.sources import Frame  # noqa: E402

WEIGHTS = DEFAULT_WEIGHTS  # the pose model the pipeline runs by default
pytestmark = pytest.mark.skipif(not WEIGHTS.is_file(), reason="no shipped weights")


@pytest.fixture(scope="module")
def sim_frames():
    import cv2

    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    sc = Scenario(seed=77, frames=24, distractors={"people": 0, "machines": 0, "buckets": 0})
    frames = list(SimulatorSource(sc))
    # frames whose rack is whole and in view (box inside the image with a margin)
    whole = []
    for f in frames:
        lab = f.meta["sim"].labels
        if lab.box_xyxy is not None and (lab.keypoints_2d[:, 2] == 2).all():
            whole.append(f)
    assert whole, "the scenario shows no whole rack"
    return whole, cv2


def detector():
    from vibrack.detect.onnx_detector import OnnxRackDetector

    return OnnxRackDetector(WEIGHTS)


def iou(a, b):
    x0, y0 = np.maximum(a[:2], b[:2])
    x1, y1 = np.minimum(a[2:], b[2:])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    area = lambda r: (r[2] - r[0]) * (r[3] - r[1])  # noqa: E731
    return inter / (area(a) + area(b) - inter)


def test_two_racks_in_view_keep_the_closest_and_count_both(sim_frames):
    frames, cv2 = sim_frames
    f = frames[0]
    box = f.meta["sim"].labels.box_xyxy
    img = f.image.copy()
    H, W = img.shape[:2]
    # a second, farther rack: this frame's rack at half size, pasted where the first is not
    x0, y0, x1, y1 = np.round(box).astype(int)
    patch = cv2.resize(img[y0:y1, x0:x1], ((x1 - x0) // 2, (y1 - y0) // 2))
    ph, pw = patch.shape[:2]
    px = 8 if x0 > W / 2 else W - pw - 8
    py = 8 if y0 > H / 2 else H - ph - 8
    img[py : py + ph, px : px + pw] = patch
    det = detector().detect(img)
    assert det is not None
    assert det.racks_in_view >= 2
    assert iou(det.box_xyxy, box) > 0.5  # the kept one is the near, large rack
    est = AnglePipeline(detector_keypoints(detector())).process(Frame(0, 0.0, img))
    assert est.racks_in_view == det.racks_in_view
    assert est.to_record()["racks_in_view"] >= 2


def test_a_half_visible_rack_gives_a_result_with_a_reason(sim_frames):
    frames, cv2 = sim_frames
    f = frames[0]
    box = f.meta["sim"].labels.box_xyxy
    img = f.image.copy()
    # cut the picture through the middle of the rack: its left half is gone (grey)
    cut = int((box[0] + box[2]) / 2)
    img[:, :cut] = 114
    pipe = AnglePipeline(detector_keypoints(detector()))
    est = pipe.process(Frame(0, 0.0, img))
    rec = est.to_record()
    assert rec["status"] in ("ok", "failed")
    if est.result.ok:
        assert est.keypoints is not None and -90 < est.result.angle_deg <= 90
    else:
        assert est.result.reason  # e.g. missing_keypoints or no_rack, said in the record
    if est.keypoints is not None:
        hidden = est.keypoints[:, 0] < cut - 10  # points the model put in the grey half
        assert (est.keypoints[hidden, 2] < 0.9).all() or not hidden.any()


def test_no_rack_in_a_frame_of_the_empty_site(sim_frames):
    frames, _ = sim_frames
    empty = np.full_like(frames[0].image, 114)
    est = AnglePipeline(detector_keypoints(detector())).process(Frame(0, 0.0, empty))
    assert not est.result.ok and est.result.reason == "no_rack" and est.racks_in_view == 0


def test_the_mirrored_look_maps_back_onto_the_rack(sim_frames):
    """detect_mirrored reads the mirror image and maps it back: each keypoint where the
    simulator has it, about as well as the plain look (a wrong mirror or FLIP_IDX would
    put points tens of pixels off, on the other side of the rack)."""
    from vibrack.detect.runtime import rack_detector

    frames, _ = sim_frames
    plain, tracked = detector(), rack_detector(WEIGHTS)
    err = {"whole": [], "whole mirrored": [], "tracked": [], "tracked mirrored": []}
    for f in frames[:6]:
        gt = f.meta["sim"].labels.keypoints_2d[:, :2]
        d, m = plain.detect(f.image), plain.detect_mirrored(f.image)
        assert d is not None and m is not None
        assert iou(m.box_xyxy, f.meta["sim"].labels.box_xyxy) > 0.8
        # the same look through the tracked, refined detector (on the last crop)
        t = tracked.detect(f.image)
        box = tracked.detector.box.copy()
        tm = tracked.detect_mirrored(f.image)
        assert t is not None and tm is not None
        np.testing.assert_array_equal(tracked.detector.box, box)  # the track is not moved
        for key, det in zip(err, (d, m, t, tm), strict=True):
            err[key].append(np.linalg.norm(det.keypoints[:, :2] - gt, axis=1))
    med = {k: float(np.median(v)) for k, v in err.items()}
    assert med["whole mirrored"] < 1.5 * med["whole"] + 1.0, med
    assert med["tracked mirrored"] < 2.0 and med["tracked"] < 2.0, med


def test_the_recropped_looks_map_back_onto_the_rack(sim_frames):
    """detect_recropped looks at the frame just seen through the other crops (plain and
    mirrored) and maps the points back to the image: each where the simulator has it
    (a crop placed or scaled wrongly would put them tens of pixels off); the track is
    left as it is, and there is no such look after a frame without a rack."""
    from vibrack.detect.runtime import rack_detector
    from vibrack.pipeline import RECROP_SCALES

    frames, _ = sim_frames
    tracked = rack_detector(WEIGHTS)
    err: dict[tuple, list] = {}
    for f in frames[:6]:
        gt = f.meta["sim"].labels.keypoints_2d[:, :2]
        assert tracked.detect(f.image) is not None
        box = tracked.detector.box.copy()
        for scale in RECROP_SCALES:
            for mirrored in (False, True):
                det = tracked.detect_recropped(f.image, scale, mirrored)
                assert det is not None
                err.setdefault((scale, mirrored), []).append(
                    np.linalg.norm(det.keypoints[:, :2] - gt, axis=1)
                )
        np.testing.assert_array_equal(tracked.detector.box, box)  # the track is not moved
    med = {k: float(np.median(v)) for k, v in err.items()}
    assert max(med.values()) < 2.0, med
    empty = np.full_like(frames[0].image, 114)
    assert tracked.detect(empty) is None
    assert tracked.detect_recropped(empty, RECROP_SCALES[0]) is None
