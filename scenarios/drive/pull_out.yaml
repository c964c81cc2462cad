# NHTSA pre-crash typology "vehicle(s) parking, same direction" (codiff drive): a car pulls out
# of a row of parked vans into the ego's lane as the ego comes by; the vans hide it from the ego.
# A roadside unit across the road sees the row.
name: drive_pull_out
random_seed: 1
frames: 150
network:
  kind: plain
  plain:
    nodes: ../networks/straight.nod.xml
    edges: ../networks/straight.edg.xml
demand:
  period: 0      # no random trips: the scene's own vehicles
  warmup: 0
sumo:
  time_to_teleport: -1
agents:
  connected_vehicles: 1
  ids: [ego]
  comm_range: 150
rsus:
  - junction: A
    offset: [148, 9]     # across the road from the car that pulls out
    face_junction: false
    heading: -90
lidar:
  world:
    buildings: false
drive:
  typology: pull_out
  pull_out:
    ego_speed: [11, 14]
    time_to_reach: [1.2, 2.0]
    puller_speed: [3, 5]
    lane_change: 2.0
    parked: 6
    puller_distance: 120
