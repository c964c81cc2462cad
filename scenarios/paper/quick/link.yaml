# codiff paper --quick: AP against the link's bandwidth, two bandwidths.
scenarios: [scenarios/intersection.yaml]
seeds: [21, 22]
frames: 20
scan_every: 5
threads: 1
noise: [0.2]
delays_ms: [100]
methods: [none, late, fcooper]
aligners: [pcm]
variants:
  - {name: unlimited, link_mbps: 0}
  - {name: 100Mbps, link_mbps: 100}
