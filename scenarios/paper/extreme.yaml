# codiff paper, table (j): extreme noise with 400 ms delay.
scenarios: [scenarios/intersection.yaml, scenarios/urban_grid.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.6, 0.8, 1.0]
delays_ms: [400]
methods: [none, late, late-mc, fcooper, fcooper-mc, attfuse, v2xvit, codiff]
aligners: [pcm]
