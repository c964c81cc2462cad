# A 5 × 5 grid of 150 m city blocks with two roadside units on neighbouring junctions and three
# connected vehicles around them: vehicles and infrastructure together, the V2XSet-like case.
name: urban_rsu
random_seed: 13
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
  connected_vehicles: 3
  selection: cluster
  replacement: out_of_range
  comm_range: 100
rsus:
  - junction: C2
    offset: [-14, -14]
    mast_height: 5.5
  - junction: B2
    offset: [14, 14]
    mast_height: 5.5
