# codiff paper, table (a): AP under pose noise with 100 ms delay, every method x aligner, on the
# three families standing in for the paper's datasets. Paths: from the checkout's root.
scenarios: [scenarios/intersection.yaml, scenarios/urban_rsu.yaml, scenarios/urban_grid.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.0, 0.2, 0.4]
delays_ms: [100]
methods: [none, late, late-mc, early, fcooper, fcooper-mc, attfuse, coalign, v2vnet, v2xvit,
          codiff, codiff-base]
aligners: [none, pcm, coalign, roco]
