# codiff paper --quick, ablation (f): concat against no condition.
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
  - {name: concat, fusion_weights: {codiff: models/ablations/tcm_concat_tau32.pt}}
  - {name: none, fusion_weights: {codiff: models/ablations/tcm_none_tau32.pt}}
