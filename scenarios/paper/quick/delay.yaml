# codiff paper --quick, figure (b): two delays.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.2]
delays_ms: [0, 200]
methods: [none, late, late-mc, attfuse, codiff]
aligners: [pcm]
