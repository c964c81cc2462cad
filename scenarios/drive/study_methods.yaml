# Late fusion and AttFuse (the feature method named before the run) against ego-only on held-out
# seeds 101-120 of the three scenes where ego-only crashes, σ 0 and no delay; each method's
# open-loop AP (the same seeds, the ego SUMO-driven) beside its closed-loop AP.
drive:
  scenes:
    - scenarios/drive/stopped_lead.yaml
    - scenarios/drive/crossing.yaml
    - scenarios/drive/left_turn.yaml
  seeds: [101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117,
          118, 119, 120]
  sources: [none, late, attfuse]
  open_loop: true
