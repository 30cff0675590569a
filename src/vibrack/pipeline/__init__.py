"""From frames to the rack angle (the paper's Figure 2), one API the CLI, the terminal
and the evaluation share.

Data flow, one module each::

    sources.py         video file, image folder, RTSP/HTTP stream, camera, the simulator -> Frame
    sampling.py        the frames a camera at the site rate keeps (4 frames/s on site)
    prefetch.py        each frame's detection run a frame ahead of the solver
    looks.py           detector -> keypoints; further looks at a refused frame
    angle_pipeline.py  keypoints -> sequence estimator -> per-frame angle -> filter -> per second

Usage::

    from vibrack.pipeline import AnglePipeline, detector_keypoints
    from vibrack.pipeline.sources import open_source
"""

from vibrack.pipeline.angle_pipeline import (
    MAX_START_UP_HOLD_S,
    AnglePipeline,
    FrameEstimate,
    PipelineRun,
    SecondEstimate,
    StartUpHold,
    oracle_keypoints,
    per_second,
    run_pipeline,
    run_pipeline_frames,
)
from vibrack.pipeline.looks import (
    MIN_KEYPOINT_CONF,
    RECROP_SCALES,
    SECOND_LOOK_REASONS,
    DetectorKeypoints,
    KeypointsFn,
    detector_keypoints,
    guessed_point_weights,
    keypoint_weights,
    solve_with_second_look,
)
from vibrack.pipeline.sources import Frame

__all__ = [
    "MAX_START_UP_HOLD_S",
    "MIN_KEYPOINT_CONF",
    "RECROP_SCALES",
    "SECOND_LOOK_REASONS",
    "AnglePipeline",
    "DetectorKeypoints",
    "Frame",
    "FrameEstimate",
    "KeypointsFn",
    "PipelineRun",
    "SecondEstimate",
    "StartUpHold",
    "detector_keypoints",
    "guessed_point_weights",
    "keypoint_weights",
    "oracle_keypoints",
    "per_second",
    "run_pipeline",
    "run_pipeline_frames",
    "solve_with_second_look",
]
