# codiff paper, ablation (h): codiff's compression rate τ, on condition.yaml's cells.
scenarios: [scenarios/intersection.yaml, scenarios/urban_grid.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.4]
delays_ms: [100]
methods: [codiff, codiff-base]
aligners: [pcm]
variants:
  - {name: tau32, fusion_weights: {codiff: models/ablations/tcm_concat_tau32.pt}}
  - {name: tau16, fusion_weights: {codiff: models/ablations/tcm_concat_tau16.pt}}
  - {name: tau64, fusion_weights: {codiff: models/ablations/tcm_concat_tau64.pt}}
