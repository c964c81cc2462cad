# codiff paper --quick, table (j): σ 0.8 with 400 ms delay.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.8]
delays_ms: [400]
methods: [none, late, late-mc, attfuse, codiff]
aligners: [pcm]
