# codiff paper --quick, ablation (d): both terms against the nearest box.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.4]
delays_ms: [100]
methods: [late, codiff]
aligners: [none, pcm]
variants:
  - {name: both, similarity: both}
  - {name: nearest, similarity: nearest}
