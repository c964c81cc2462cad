# codiff paper, ablation (f): codiff's condition mode, each a TCM fine-tuned from the shipped
# recipe's stage-2 checkpoint with the same steps (models/ablations/, recipes in docs/tcm.md).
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
  - {name: concat, fusion_weights: {codiff: models/ablations/tcm_concat_tau32.pt}}
  - {name: add, fusion_weights: {codiff: models/ablations/tcm_add_tau32.pt}}
  - {name: none, fusion_weights: {codiff: models/ablations/tcm_none_tau32.pt}}
