name: "intersection"
random_seed: 11
frames: 2
network:
  kind: "plain"
  file: ""
  grid:
    x_number: 4
    y_number: 4
    x_length: 120.0
    y_length: 120.0
    attach_length: 0.0
  spider:
    arms: 6
    circles: 3
    space_radius: 100.0
    omit_center: false
  random:
    iterations: 50
    bidi_probability: 1.0
    min_distance: 80.0
    max_distance: 200.0
  plain:
    nodes: "networks/intersection.nod.xml"
    edges: "networks/intersection.edg.xml"
    connections: ""
    tllogics: '"
  lanes: 2
  speed_limit: 13.89
  traffic_lights: true
demand:
  period: 0.5
  end: 3600.0
  fringe_factor: 1.0
  min_distance: 300.0
  warmup: 90.0
  mix:
    passenger: 0.82
    van: 0.07
    truck: 0.04
    bus: 0.02
    motorcycle: 0.05
    bicycle: 0.0
sumo:
  backend: "libsumo"
  host: "127.0.0.1"
  port: 0
  step: 0.1
  time_to_teleport: 300.0
agents:
  connected_vehicles: 2
  classes: ["car"]
  selection: "cluster"
  replacement: "out_of_range"
  comm_range: 100.0
  mount:
    x: 0.0
    y: 0.0
    z: 1.9
rsus: [{junction: "C", offset: [-14.0, -14.0], mast_height: 5.5, face_junction: true, heading: 0.0}]
lidar:
  vehicle:
    model: "hdl64"
    columns: 0
    rate: 0.0
    min_range: 0.0
    max_range: 0.0
    range_noise: -1.0
    channels: 32
    fov_up: 10.0
    fov_down: -30.0
    elevations: []
  rsu:
    model: "vls128"
    columns: 0
    rate: 0.0
    min_range: 0.0
    max_range: 0.0
    range_noise: -1.0
    channels: 32
    fov_up: 10.0
    fov_down: -30.0
    elevations: []
  physics:
    random_dropoff: 0.0
    intensity_dropoff: true
    motion_distframes: false
    weather: "clear"
    attenuation: -1.0
    backscatter: -1.0
  world:
    buildings"
random_seed: 11
frames: 2
network:
  kind: "plain"
  file: ""
  grid:
    x_number: 4
    y_number: 4
    x_length: 120.0
    y_length: 120.0
    attach_length: 0.0
  spider:
    arms: 6
    circles: 3
    space_radius: 100.0
    omit_center: false
  random:
    iterations: 50
    bidi_probability: 1.0
    min_distance:
  range: [-140.8, -40.0, -3.0, 140.8, 40.0, 1.0]
  min_points: 1
