# codiff paper: AP against the link's bandwidth (not in the paper). A message's age is its delay
# plus its size over the bandwidth and a sender sends one at a time, so what sends most ages
# most; the same episodes for every bandwidth. The OPV2V-like family's three senders all send maps.
scenarios: [scenarios/intersection.yaml, scenarios/urban_grid.yaml]
seeds: [21, 22, 23]
frames: 100
scan_every: 5
threads: 1
noise: [0.2]
delays_ms: [100]
methods: [none, late, late-mc, early, fcooper, attfuse, codiff, codiff-latent]
aligners: [pcm]
variants:
  - {name: unlimited, link_mbps: 0}
  - {name: 1000Mbps, link_mbps: 1000}
  - {name: 100Mbps, link_mbps: 100}
  - {name: 27Mbps, link_mbps: 27}
