postprocess:
  score_threshold: 0.0
  nms_iou: 1.0
