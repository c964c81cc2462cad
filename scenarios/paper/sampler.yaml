# codiff paper, ablation (g): codiff's sampler × steps.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.4]
delays_ms: [100]
methods: [codiff, codiff-base]
aligners: [pcm]
variants:
  - {name: ddim_k1, tcm_sampler: ddim, tcm_steps: 1}
  - {name: ddim_k2, tcm_sampler: ddim, tcm_steps: 2}
  - {name: ddim_k4, tcm_sampler: ddim, tcm_steps: 4}
  - {name: ddim_k8, tcm_sampler: ddim, tcm_steps: 8}
  - {name: ddim_k10, tcm_sampler: ddim, tcm_steps: 10}
  - {name: ddpm_k1, tcm_sampler: ddpm, tcm_steps: 1}
  - {name: ddpm_k2, tcm_sampler: ddpm, tcm_steps: 2}
  - {name: ddpm_k4, tcm_sampler: ddpm, tcm_steps: 4}
  - {name: ddpm_k8, tcm_sampler: ddpm, tcm_steps: 8}
  - {name: ddpm_k10, tcm_sampler: ddpm, tcm_steps: 10}
