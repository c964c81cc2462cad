scenarios: [scenarios/intersection.yaml, scenarios/urban_grid.yaml]
seeds: [21, 22, 23]
noise: [0.4]
delays_ms: [100]
methods: [none, attfuse, codiff, codiff-latent]
aligners: [pcm]
frames: 100
scan_every: 5
