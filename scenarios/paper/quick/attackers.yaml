# codiff paper --quick, table (k): honest against five ghost vehicles.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.2]
delays_ms: [100]
methods: [none, late, attfuse, codiff]
aligners: [pcm]
variants:
  - {name: honest}
  - {name: ghost5, attackers: [{agents: [1], kind: ghost, count: 5}]}
