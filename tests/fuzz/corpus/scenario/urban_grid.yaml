# A 5 × 5 grid of 150 m city blocks with signalised junctions and four connected vehicles that
# stay within communication range of each other: the OPV2V-like urban case.
name: urban_grid
random_seed: 7
frames: 300
network:
  kind: grid
  grid: {x_number: 5, y_number: 5, x_length: 150, y_length: 150}
  lanes: 2
demand:
  period: 0.3
  min_distance: 400
  warmup: 120
agents:
  connected_vehicles: 4
  selection: cluster
  replacement: out_of_range
  comm_range: 70
