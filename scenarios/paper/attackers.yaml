# codiff paper, table (k): every method under each attacker; agent 1 is faulty or hostile, the
# other senders stay honest.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.2]
delays_ms: [100]
methods: [none, late, late-mc, early, fcooper, fcooper-mc, attfuse, coalign, v2vnet, v2xvit,
          codiff, codiff-base]
aligners: [pcm]
variants:
  - {name: honest}
  - {name: ghost5, attackers: [{agents: [1], kind: ghost, count: 5}]}
  - {name: pose_5m_5deg, attackers: [{agents: [1], kind: pose_offset, offset_m: 5, offset_deg: 5}]}
  - {name: pose_2km, attackers: [{agents: [1], kind: pose_offset, offset_m: 2000, offset_deg: 5}]}
  - {name: replay_1s, attackers: [{agents: [1], kind: replay, age_ms: 1000, stamp: current}]}
  - {name: nonfinite_pose, attackers: [{agents: [1], kind: nonfinite, field: pose, value: nan}]}
  - {name: nonfinite_points, attackers: [{agents: [1], kind: nonfinite, field: points, value: inf}]}
