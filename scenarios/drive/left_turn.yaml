# NHTSA pre-crash typology "left turn across path, opposite direction" (codiff drive): the ego
# turns left at an unsignalised junction; an oncoming truck waits in its turn lane and hides the
# oncoming car in the through lane beside it, which does not yield. The truck is connected.
name: drive_left_turn
random_seed: 1
frames: 200
network:
  kind: plain
  plain:
    nodes: ../networks/left_turn.nod.xml
    edges: ../networks/left_turn.edg.xml
demand:
  period: 0      # no random trips: the scene's own vehicles
  warmup: 0
sumo:
  time_to_teleport: -1
agents:
  connected_vehicles: 2
  ids: [ego, truck]
  classes: [car, truck]
  comm_range: 150
lidar:
  world:
    buildings: false
drive:
  typology: left_turn
  left_turn:
    ego_speed: [8, 10]
    foe_speed: [11, 14]
    arrival_gap: [0.0, 1.0]
    ego_distance: 60
