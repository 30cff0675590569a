"""LSKA from its definition, and the model YAMLs built through Ultralytics' parser."""

import json
import os
import subprocess
import sys

import pytest
import torch

from vibrack.detect.lska import LSKA, LSKA_KERNELS, SPPF_LSKA
from vibrack.detect.register import model_yaml, register


@pytest.mark.parametrize("k", sorted(LSKA_KERNELS))
def test_lska_keeps_the_shape_and_uses_the_kernel_table(k):
    m = LSKA(8, k)
    x = torch.randn(2, 8, 40, 40)
    assert m(x).shape == x.shape
    k0, ks, dil = LSKA_KERNELS[k]
    assert m.conv0h.kernel_size == (1, k0) and m.conv0v.kernel_size == (k0, 1)
    assert m.conv_spatial_h.kernel_size == (1, ks) and m.conv_spatial_h.dilation[1] == dil
    assert m.conv0h.groups == 8 and m.conv1.kernel_size == (1, 1)
    # the receptive field of the separable chain is the nominal k
    rf = (k0 - 1) + (ks - 1) * dil + 1
    assert rf == k


def test_lska_is_an_attention_gate():
    m = LSKA(4, 7)
    with torch.no_grad():
        m.conv1.weight.zero_()
        m.conv1.bias.fill_(1.0)
    x = torch.randn(1, 4, 16, 16)
    assert torch.allclose(m(x), x)  # attention of ones leaves the input as it is


def test_bad_kernel_is_refused():
    with pytest.raises(ValueError, match="one of"):
        LSKA(8, 9)


def test_sppf_lska_shapes():
    assert SPPF_LSKA(64, 64)(torch.randn(1, 64, 10, 10)).shape == (1, 64, 10, 10)


@pytest.mark.parametrize("scale", ["n", "s", "m"])
def test_lska_yamls_build_and_carry_the_modules(scale):
    register()
    from ultralytics import YOLO

    lska = YOLO(str(model_yaml(f"yolov8{scale}-pose-lska")), task="pose")
    base = YOLO(str(model_yaml(f"yolov8{scale}-pose")), task="pose")
    kinds = {type(m).__name__ for m in lska.model.modules()}
    assert {"LSKA", "SPPF_LSKA"} <= kinds
    assert lska.model.kpt_shape == [10, 3]
    n_lska = sum(p.numel() for p in lska.model.parameters())
    n_base = sum(p.numel() for p in base.model.parameters())
    assert n_base < n_lska < 1.2 * n_base
    out = lska.model(torch.zeros(1, 3, 160, 160))
    assert out is not None


def test_the_ultralytics_peer_builds_offline_with_the_racks_keypoints():
    """YOLO11-Pose (Table 3's peer) comes from Ultralytics' own YAML, at the named scale,
    with the data set's 10 keypoints and one class in place of COCO's 17 and 80."""
    from ultralytics.nn.tasks import PoseModel

    model = PoseModel(model_yaml("yolo11n-pose"), nc=1, data_kpt_shape=(10, 3), verbose=False)
    assert tuple(model.kpt_shape) == (10, 3)
    assert model.yaml["scale"] == "n"
    lska = yolo_params("yolov8n-pose-lska")
    assert 0.5 * lska < sum(p.numel() for p in model.parameters()) < 1.5 * lska


def yolo_params(name: str) -> int:
    register()
    from ultralytics import YOLO

    return sum(p.numel() for p in YOLO(str(model_yaml(name)), task="pose").model.parameters())


def test_unknown_model_names_are_listed():
    with pytest.raises(FileNotFoundError, match="yolov8n-pose-lska"):
        model_yaml("yolov9-pose")


def test_a_trained_checkpoint_loads_in_a_fresh_process(tiny_run):
    """Pickled class paths: a new interpreter that never imported vibrack loads it."""
    best = tiny_run / "weights" / "best.pt"
    code = (
        "import sys; from ultralytics import YOLO; m = YOLO(sys.argv[1]);"
        "names = {type(x).__name__ for x in m.model.modules()};"
        "assert 'LSKA' in names and 'SPPF_LSKA' in names, names; print('ok')"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(best)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr[-2000:]


def test_the_trained_model_exports_to_onnx(tiny_run):
    from ultralytics import YOLO

    path = YOLO(str(tiny_run / "weights" / "best.pt")).export(
        format="onnx", imgsz=160, simplify=False, dynamic=False
    )
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (out,) = sess.run(None, {sess.get_inputs()[0].name: torch.zeros(1, 3, 160, 160).numpy()})
    assert out.shape[1] == 4 + 1 + 3 * 10  # box, class score, 10 keypoints x (x, y, conf)


def test_onnx_detector_matches_ultralytics_predict(tiny_run, tiny_dataset):
    """Our ONNX Runtime path (letterbox, decode, NMS, back to pixels) = Ultralytics' predict."""
    import cv2
    import numpy as np
    from ultralytics import YOLO

    from vibrack.detect.onnx_detector import OnnxRackDetector

    best = tiny_run / "weights" / "best.pt"
    onnx_path = YOLO(str(best)).export(format="onnx", imgsz=160, simplify=False, dynamic=False)
    image_path = sorted((tiny_dataset.parent / "images" / "val").glob("*.jpg"))[0]
    image = cv2.imread(str(image_path))
    ref = YOLO(str(best)).predict(image, imgsz=160, conf=0.0, iou=0.7, max_det=300, verbose=False)[
        0
    ]
    ours = OnnxRackDetector(onnx_path, conf=0.0, iou=0.7).raw(image)
    assert len(ours) > 0 and len(ref.boxes) > 0
    top_ref = int(np.argmax(ref.boxes.conf.numpy()))
    top_ours = int(np.argmax(ours[:, 4]))
    np.testing.assert_allclose(ours[top_ours, :4], ref.boxes.xyxy.numpy()[top_ref], atol=0.5)
    np.testing.assert_allclose(ours[top_ours, 4], ref.boxes.conf.numpy()[top_ref], atol=1e-3)
    kp_ref = ref.keypoints.data.numpy()[top_ref]
    np.testing.assert_allclose(ours[top_ours, 5:].reshape(10, 3)[:, :2], kp_ref[:, :2], atol=0.5)


def test_evaluate_detector_cli_prints_the_documented_json(tiny_run, tiny_dataset):
    import json

    from typer.testing import CliRunner

    from vibrack.cli import app

    res = CliRunner().invoke(
        app,
        [
            "evaluate-detector",
            "--data",
            str(tiny_dataset.parent),
            "--weights",
            str(tiny_run / "weights" / "best.pt"),
            "--imgsz",
            "160",
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    for key in ("ap50", "ap50_95", "ar", "kpt_err_px", "params_m", "size_mb", "latency_ms"):
        assert key in out
    assert 3.0 < out["params_m"] < 4.0 and out["images"] == 4 and 0.0 <= out["ap50"] <= 1.0


def test_evaluate_detector_track_mode_runs_sequences(tiny_run, tiny_dataset):
    from vibrack.detect.evaluate import evaluate_detector

    onnx = next((tiny_run / "weights").glob("*.onnx"), None) or (tiny_run / "weights" / "best.pt")
    out = evaluate_detector(tiny_dataset.parent, onnx, imgsz=160, quiet=True, track=True)
    assert out["mode"] == "track-and-crop" and out["images"] == 4


def test_estimate_a_short_video_file_end_to_end(tiny_run, tiny_dataset, tmp_path):
    """A video file through the ONNX detector and the pipeline: one line per frame, per
    second and a summary; failures carry a reason."""
    import json
    import subprocess
    import sys

    import cv2
    from ultralytics import YOLO

    onnx = YOLO(str(tiny_run / "weights" / "best.pt")).export(
        format="onnx", imgsz=160, simplify=False
    )
    images = sorted((tiny_dataset.parent / "images").rglob("*.jpg"))
    video = tmp_path / "clip.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 2.0, (320, 320))
    for p in images:
        w.write(cv2.imread(str(p)))
    w.release()
    out = tmp_path / "res.jsonl"
    ann = tmp_path / "ann.mp4"
    cmd = [
        sys.executable,
        "-m",
        "vibrack.cli",
        "estimate",
        str(video),
        "--weights",
        str(onnx),
        "--out",
        str(out),
        "--annotate",
        str(ann),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    frames = [x for x in lines if x["type"] == "frame"]
    assert len(frames) == len(images)
    assert all(f["status"] == "ok" or f["reason"] for f in frames)
    assert lines[-1]["type"] == "summary" and lines[-1]["frames"] == len(images)
    assert ann.is_file() and ann.stat().st_size > 0


def test_bench_reports_both_pipelines(tiny_run, tiny_dataset):
    from ultralytics import YOLO

    from vibrack.apps.bench import bench
    from vibrack.detect.runtime import POSE_THREADS

    best = tiny_run / "weights" / "best.pt"
    onnx = YOLO(str(best)).export(format="onnx", imgsz=160, simplify=False)
    out = bench(tiny_dataset.parent / "images", onnx, best, n=6, passes=2)
    assert (
        out["frames"] == 6
        and out["ours_fps"] > 0
        and out["ultralytics_predict_fps"] > 0
        and out["solver_ms"] >= 0
    )
    # two alternating passes each, the medians between their extremes
    assert len(out["ours_fps_passes"]) == len(out["ultralytics_predict_fps_passes"]) == 2
    assert min(out["ours_fps_passes"]) <= out["ours_fps"] <= max(out["ours_fps_passes"])
    assert out["ours_ahead_passes"] in (0, 1, 2)
    # ours on the pose threads asked for; Ultralytics on every core, as it runs by default
    assert out["threads"] == POSE_THREADS and out["ultralytics_threads"] == os.cpu_count()


def test_bench_with_an_unusable_pt_says_so_in_one_line(tiny_dataset, tmp_path):
    """Ultralytics' side runs in a child process; a .pt it cannot load is one error."""
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    cmd = [sys.executable, "-m", "vibrack.cli", "bench", "--images", str(tiny_dataset.parent)]
    cmd += ["--pt", str(bad), "--frames", "2", "--refiner", "none"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    assert "bad.pt" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-2000:]


def test_bench_alone_simulates_its_frames_and_times_both_pipelines(tmp_path):
    """``vibrack bench --json`` with no folder and no .pt: it simulates one camera's
    frames (seeded, once, into the cache) and times the shipped models, ours and
    Ultralytics' predict of the shipped .pt, in one JSON object."""
    from vibrack.detect.runtime import WEIGHTS_DIR

    if not (WEIGHTS_DIR / "rack_pose.pt").is_file():
        pytest.skip("no shipped weights/rack_pose.pt")
    env = {**os.environ, "VIBRACK_CACHE": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "vibrack.cli", "bench", "--json", "--frames", "6"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["frames"] == 6 and out["cameras"] == 1
    assert out["ours_fps"] > 0 and out["ultralytics_predict_fps"] > 0
    frames = list((tmp_path / "cache" / "bench").rglob("*.jpg"))
    assert len(frames) == 6  # simulated once, kept for the next run
