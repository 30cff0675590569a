"""The keypoint detector: LSKA-YOLOv8-Pose (Ultralytics) for training and export, an
ONNX Runtime detector for inference, track-and-crop, and a keypoint refiner (a second
stage on full-resolution patches); ``runtime.rack_detector`` assembles them.

Importing this package registers the LSKA modules with Ultralytics' model parser
(:func:`vibrack.detect.register.register`); a checkpoint that holds them imports
``vibrack.detect.lska`` when unpickled, which registers them too.
"""
