# SRR-Net defaults (SPEC §2). Every key: unit and reason. Override with --set a.b=value.

model:
  scale: n            # n | s | m: YOLO11 depth/width/max-channel multipliers (model.py SCALES)
  variant: srr        # srr | seg | det: srr adds the ripeness branch, det drops masks and ripeness
  reg_max: 16         # DFL bins per box side (distances 0..15 in stride units), as YOLO11
  num_masks: 32       # mask prototypes / coefficients per instance, as YOLO11-seg
  ripeness_max: 1.1   # upper end of the ripeness range (score in [0, 1.1], SPEC §2); head output = sigmoid * this

loss:
  box: 7.5            # CIoU gain (YOLO11 default)
  cls: 0.5            # BCE classification gain (YOLO11 default)
  dfl: 1.5            # distribution focal loss gain (YOLO11 default)
  mask: 7.5           # mask BCE gain, YOLO11-seg's box gain applied to masks (ultralytics default 7.5)
  ripeness: 5.0       # L1 gain: MAE on [0, 1.1] is ~10x smaller than a CIoU loss, so lift it near the box term
  topk: 10            # task-aligned assigner: candidates per GT
  alpha: 0.5          # assigner: exponent of the class score in the alignment metric
  beta: 6.0           # assigner: exponent of the IoU in the alignment metric

postprocess:
  conf: 0.25          # minimum class score kept after decoding (ultralytics predict default)
  iou: 0.7            # NMS IoU threshold (class-aware), as YOLO11
  max_det: 300        # detections kept per image after NMS
  ripe_threshold: 0.8 # ripeness >= this → ripe (SPEC §2 Decision)

augment:              # training augmentations (harvest/datasets/transforms.py); validation only letterboxes
  mosaic: 1.0         # probability of a 4-image mosaic: more instances and scales per batch
  degrees: 0.0        # max rotation, degrees: the arm camera is mounted level, plants grow upright
  translate: 0.1      # max shift, fraction of the image size
  scale: 0.5          # scale gain range 1 ± scale: fruit distance to the camera varies
  shear: 0.0          # max shear, degrees: a fixed pinhole camera does not shear
  fliplr: 0.5         # probability of a horizontal flip: the bed looks the same mirrored
  flipud: 0.0         # probability of a vertical flip: off, fruit hang down and the gripper comes from below
  hsv_h: 0.0          # hue jitter, fraction of the hue circle: OFF because ripeness is read from colour (a hue shift relabels red as orange)
  hsv_s: 0.7          # saturation gain range 1 ± hsv_s: camera and lighting differences
  hsv_v: 0.4          # brightness gain range 1 ± hsv_v: day, overcast, LED and night lighting
  min_area: 8.0       # px² at the output size: smaller visible remnants of clipped instances are dropped
