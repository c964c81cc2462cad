# codiff paper --quick, ablation (h): τ 32 against 64.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.4]
delays_ms: [100]
methods: [codiff, codiff-base]
aligners: [pcm]
variants:
  - {name: tau32, fusion_weights: {codiff: models/ablations/tcm_concat_tau32.pt}}
  - {name: tau64, fusion_weights: {codiff: models/ablations/tcm_concat_tau64.pt}}
