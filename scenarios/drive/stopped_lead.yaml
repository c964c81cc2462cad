# NHTSA pre-crash typology "lead vehicle stopped" (codiff drive): the ego follows a truck on a
# two-lane road; a car stands in their lane ahead; the truck, which hides it from the ego and
# is itself connected, changes lanes at the last moment.
name: drive_stopped_lead
random_seed: 1
frames: 120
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
  connected_vehicles: 2
  ids: [ego, truck]
  classes: [car, truck]
  comm_range: 150
lidar:
  world:
    buildings: false
drive:
  typology: stopped_lead
  stopped_lead:
    speed: [22, 26]
    headway: [0.6, 1.0]
    cut_out: [0.4, 0.9]
    lead_distance: 160
