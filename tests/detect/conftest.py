import pytest

pytest.importorskip(
    "ultralytics", reason="the detector needs the detect extra: pip install -e '.[detect]'"
)
torch = pytest.importorskip("torch")


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A few simulated 320 x 320 frames in two sequences (train / val)."""
    from vibrack.sim.dataset import simulate
    from vibrack.sim.scenario import Scenario

    out = tmp_path_factory.mktemp("tiny_ds")
    sc = Scenario(
        seed=21, frames=4, sequences=2, val_fraction=0.5, camera={"width": 320, "height": 320}
    )
    simulate(sc, out, quiet=True)
    return out / "data.yaml"


@pytest.fixture(scope="session")
def tiny_run(tiny_dataset, tmp_path_factory):
    """One epoch of LSKA-YOLOv8n-Pose on the tiny data set (the CI end-to-end path), run
    as a user runs it: ``vibrack train`` in its own process.  (In the test process
    MuJoCo's EGL context is already loaded, and torch's deterministic set-up then
    crashes loading its CUDA bindings beside it.)"""
    import subprocess
    import sys

    project = tmp_path_factory.mktemp("runs")
    cmd = [
        sys.executable,
        "-m",
        "vibrack.cli",
        "train",
        "--data",
        str(tiny_dataset),
        "--epochs",
        "1",
        "--imgsz",
        "160",
        "--batch",
        "4",
        "--project",
        str(project),
        "--name",
        "tiny",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return project / "tiny"
