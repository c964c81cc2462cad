# A signalised 4-way junction with a roadside unit on its south-west corner and two connected
# vehicles near it: the DAIR-V2X-like vehicle-infrastructure case.
name: intersection
random_seed: 11
frames: 300
network:
  kind: plain
  plain:
    nodes: networks/intersection.nod.xml
    edges: networks/intersection.edg.xml
demand:
  period: 0.5
  min_distance: 300
  fringe_factor: 1
  warmup: 90
agents:
  connected_vehicles: 2
  selection: cluster
  replacement: out_of_range
  comm_range: 100
rsus:
  - junction: C
    offset: [-14, -14]
    mast_height: 5.5
