# codiff paper --quick, table (a): main.yaml on one family, fewer methods, seeds and ticks.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.0, 0.4]
delays_ms: [100]
methods: [none, late, late-mc, attfuse, codiff, codiff-base]
aligners: [none, pcm]
