# codiff paper --quick, ablation (e): τ2 of 2 and 3 m.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.4]
delays_ms: [100]
methods: [codiff]
aligners: [pcm]
variants:
  - {name: tau2_2, tau2: 2}
  - {name: tau2_3, tau2: 3}
