# A 1.6 km, 3+3-lane motorway with an on-ramp merging into the eastbound carriageway
# (hand-written node/edge/connection files through netconvert); three connected vehicles.
name: highway
random_seed: 5
frames: 300
network:
  kind: plain
  plain:
    nodes: networks/highway.nod.xml
    edges: networks/highway.edg.xml
    connections: networks/highway.con.xml
demand:
  period: 0.1
  min_distance: 500
  fringe_factor: 1
  warmup: 90
  mix: {passenger: 0.75, van: 0.08, truck: 0.12, bus: 0.03, motorcycle: 0.02}
agents:
  connected_vehicles: 3
  selection: cluster
  replacement: out_of_range
  comm_range: 150
lidar:
  world: {building_setback: 25, min_height: 4, max_height: 12}
