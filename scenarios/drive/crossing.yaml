# NHTSA pre-crash typology "straight crossing paths" (codiff drive): the ego crosses an
# unsignalised junction on the major road while a foe on the minor road, hidden by corner
# buildings, does not yield. A roadside unit on the junction's corner sees both roads.
name: drive_crossing
random_seed: 1
frames: 120
network:
  kind: plain
  plain:
    nodes: ../networks/crossing.nod.xml
    edges: ../networks/crossing.edg.xml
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
  - junction: C
    offset: [-5, -5]
    mast_height: 5.5
lidar:
  world:
    buildings: false   # the scene's corner buildings only
drive:
  typology: crossing
  crossing:
    ego_speed: [12, 15]
    foe_speed: [11, 14]
    arrival_gap: [-0.6, 0.6]
    ego_distance: 70
    building_setback: 7
