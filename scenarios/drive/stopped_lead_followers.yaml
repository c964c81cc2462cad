# The stopped lead (stopped_lead.yaml) with two connected cars behind the ego that the planner
# drives too, each on what the perception source gives it as the receiving agent: when the ego
# brakes hard for the car the truck uncovers, can they stop behind it?
name: drive_stopped_lead_followers
random_seed: 1
frames: 200   # the queue behind the ego takes longer to come to rest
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
  connected_vehicles: 4
  ids: [ego, truck, follower_1, follower_2]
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
  followers: 2            # follower_1 and follower_2 behind the ego, driven by the planner too
  follower_headway: 1.0
