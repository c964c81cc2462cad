# codiff paper, ablation (e): PCM's candidate distance τ2.
scenarios: [scenarios/intersection.yaml, scenarios/urban_rsu.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.2, 0.4, 0.6, 0.8]
delays_ms: [100]
methods: [codiff]
aligners: [pcm]
variants:
  - {name: tau2_1, tau2: 1}
  - {name: tau2_2, tau2: 2}
  - {name: tau2_3, tau2: 3}
  - {name: tau2_4, tau2: 4}
