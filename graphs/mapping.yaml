graph: mapping
doc: >
  Multi-frame registration and 3D occupancy mapping. The simulated robot drives once
  round an office (50 frames, drifting odometry as the frames' poses); each frame is
  depth-smoothed (edge-preserving), registered by point-to-plane ICP against the fused
  model seeded by the odometry, and inserted into an OctoMap from its registered sensor
  origin. Writes the map as map.bt
  and its occupied cells as map_occupied.pcd at the end, and one JSON line per frame
  with the registered pose (poses.jsonl). Stateful cells: run it with the sequential or
  threaded scheduler.
outputs:
  pose: register.pose
  fused: register.fused
  map: octomap.map
  truth: kinect.truth
cells:
  kinect:
    cell: KinectSource
    params: {family: office_tour, scenes: 1, frames_per_scene: 50}  # one 50-frame tour
    discard: [truth]
  organize:
    cell: OrganizeCloud  # an unorganized cloud scattered into its camera's image
    discard: [layout]  # no labels to give back per input point
  smooth:
    cell: DepthSmoothing
  register:
    cell: RegisterFrames
    discard: [frame, fused, fitness]
  octomap:
    cell: OctoMapper
    discard: [map]
  log_poses:
    cell: JsonLinesWriter
    params: {file: poses.jsonl}  # the registered poses, a line per frame
connections:
  - kinect.cloud -> organize.cloud
  - kinect.frame -> organize.frame
  - organize.cloud -> smooth.cloud
  - smooth.cloud -> [register.cloud, octomap.cloud]
  - organize.frame -> register.frame
  - register.pose -> [octomap.pose, log_poses.value]
