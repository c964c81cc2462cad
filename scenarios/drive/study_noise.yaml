# Late fusion and AttFuse against ego-only under pose noise σ 0.4 (m and degrees) and 100 ms of
# delay, on the same held-out seeds 101-120 as the σ 0 study (scenarios/drive/study_methods.yaml).
drive:
  scenes:
    - scenarios/drive/stopped_lead.yaml
    - scenarios/drive/crossing.yaml
    - scenarios/drive/left_turn.yaml
  seeds: [101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117,
          118, 119, 120]
  sources: [none, late, attfuse]
  noise: [0.4]
  delays_ms: [100]
