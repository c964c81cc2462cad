grid:
  x_min: -48.0
  x_max: 48.0
  y_min: -48.0
  y_max: 48.0
  z_min: -0.5
  z_max: 4.5
  pillar_size: 0.4
  max_points_per_pillar: 32
  max_pillars: 16000
network:
  pillar_channels: 32
  layers: [3, 3, 3]
  channels: [32, 64, 128]
  upsample_channels: 64
anchors:
  size: [3.9, 1.6, 1.56]
  z: 0.78
  yaws: [0.0, 90.0]
  positive_iou: 0.6
  negative_iou: 0.45
loss:
  focal_alpha: 0.25
  focal_gamma: 2.0
  regression_weight: 2.0
  smooth_l1_beta: 0.1111111111111111
  direction_weight: 0.2
  uncertainty_weight: 0.25
  min_points: 5
postprocess:
  score_threshold: 0.2
  nms_iou: 0.15
  pre_nms_top: 1000
  max_detections: 100
