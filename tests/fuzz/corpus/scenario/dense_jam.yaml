# Stress: a small signalised grid fed far beyond its capacity, so that traffic stands close to
# gridlock around the connected vehicles (heavy mutual occlusion in the LiDAR).
name: dense_jam
random_seed: 3
frames: 300
network:
  kind: grid
  grid: {x_number: 4, y_number: 4, x_length: 100, y_length: 100}
  lanes: 2
demand:
  period: 0.2
  min_distance: 200
  warmup: 150
sumo:
  time_to_teleport: 120
agents:
  connected_vehicles: 5
  selection: cluster
  replacement: on_leave
  comm_range: 70
