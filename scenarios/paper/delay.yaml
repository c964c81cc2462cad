# codiff paper, figure (b): AP against delay at σ 0.2 (the paper's delay figure, DAIR-V2X-like).
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.2]
delays_ms: [0, 100, 200, 300, 400]
methods: [none, late, late-mc, fcooper, fcooper-mc, attfuse, v2xvit, codiff]
aligners: [pcm]
