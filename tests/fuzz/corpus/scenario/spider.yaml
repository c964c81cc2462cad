# A spider web of seven radial arms crossed by three ring roads: roads and vehicles at many
# headings (axis-aligned roads would hide sign errors in yaw). Kept for evaluation and format
# checks only: no training recipe uses this layout, so it stays held out.
name: spider
random_seed: 5
frames: 300
network:
  kind: spider
  spider: {arms: 7, circles: 3, space_radius: 70, omit_center: false}
  lanes: 2
demand:
  period: 0.4
  min_distance: 150
  warmup: 90
agents:
  connected_vehicles: 3
  selection: cluster
  replacement: out_of_range
  comm_range: 80
