# Late fusion and AttFuse when every partner lies (σ 0, no delay, the defence on as by default),
# on the held-out seeds 101-120 of the σ 0 study: five spoofed vehicles per message, or the
# reported pose moved 5 m and turned 5°. Each scene has one partner (the truck, or the
# crossing's RSU), so `fraction: 1` makes it the attacker. The crossing and the left turn only:
# there late fusion prevents every ego-only crash at σ 0, in the stopped lead no method does.
# Ego-only fuses no message, so it is not rerun: tools/drive_study_tables.py pairs these cells
# by seed with ego-only's cell of study_methods.yaml.
drive:
  scenes:
    - scenarios/drive/crossing.yaml
    - scenarios/drive/left_turn.yaml
  seeds: [101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116, 117,
          118, 119, 120]
  sources: [late, attfuse]
  attacks:
    - {name: ghost5, attackers: [{fraction: 1, kind: ghost, count: 5}]}
    - {name: pose_5m_5deg, attackers: [{fraction: 1, kind: pose_offset, offset_m: 5, offset_deg: 5}]}
