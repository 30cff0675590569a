# LSKA-YOLOv8m-Pose (Ren et al., Buildings 2024, 14, 3174): YOLOv8-Pose with one LSKA
# after the second C2f of the backbone and an LSKA-SPPF (LSKA after the Concat in SPPF).
# Ultralytics hands modules it does not know their arguments as written, so LSKA and
# SPPF_LSKA carry their channel counts for this scale (m: depth 0.67, width 0.75, max 768).
# Load with vibrack.detect (it registers the modules): vibrack train --model yolov8m-pose-lska

nc: 1
kpt_shape: [10, 3] # the 10 rack keypoints (vibrack.rack)
scales:
  m: [0.67, 0.75, 768]

backbone:
  - [-1, 1, Conv, [64, 3, 2]] # 0-P1/2
  - [-1, 1, Conv, [128, 3, 2]] # 1-P2/4
  - [-1, 3, C2f, [128, True]]
  - [-1, 1, Conv, [256, 3, 2]] # 3-P3/8
  - [-1, 6, C2f, [256, True]] # 4: the second C2f
  - [-1, 1, LSKA, [192, 11]] # 5: LSKA on P3 (192 channels at this scale)
  - [-1, 1, Conv, [512, 3, 2]] # 6-P4/16
  - [-1, 6, C2f, [512, True]] # 7
  - [-1, 1, Conv, [1024, 3, 2]] # 8-P5/32
  - [-1, 3, C2f, [1024, True]] # 9
  - [-1, 1, SPPF_LSKA, [576, 576, 5, 11]] # 10: SPPF with LSKA after its Concat

head:
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 7], 1, Concat, [1]] # cat backbone P4
  - [-1, 3, C2f, [512]] # 13
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 5], 1, Concat, [1]] # cat backbone P3 (after LSKA)
  - [-1, 3, C2f, [256]] # 16 (P3/8-small)
  - [-1, 1, Conv, [256, 3, 2]]
  - [[-1, 13], 1, Concat, [1]] # cat head P4
  - [-1, 3, C2f, [512]] # 19 (P4/16-medium)
  - [-1, 1, Conv, [512, 3, 2]]
  - [[-1, 10], 1, Concat, [1]] # cat head P5
  - [-1, 3, C2f, [1024]] # 22 (P5/32-large)
  - [[16, 19, 22], 1, Pose, [nc, kpt_shape]] # Pose(P3, P4, P5)
