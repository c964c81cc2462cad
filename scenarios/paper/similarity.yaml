# codiff paper, ablation (d): PCM's graph similarity terms at the paper's σ 0.2 and 0.4, and 0.8,
# where the nearest box starts to be the wrong one; aligner none is the paper's row without
# matching.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.2, 0.4, 0.8]
delays_ms: [100]
methods: [late, codiff]
aligners: [none, pcm]
variants:
  - {name: both, similarity: both}
  - {name: edge, similarity: edge}
  - {name: distance, similarity: distance}
  - {name: nearest, similarity: nearest}
