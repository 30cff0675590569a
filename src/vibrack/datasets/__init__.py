"""Keypoint data sets: Ultralytics YOLO-pose and COCO keypoints, read and written."""
