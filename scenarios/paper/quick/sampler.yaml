# codiff paper --quick, ablation (g): DDIM with 1 and 4 steps.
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
  - {name: ddim_k1, tcm_sampler: ddim, tcm_steps: 1}
  - {name: ddim_k4, tcm_sampler: ddim, tcm_steps: 4}
