graph: bin_picking
doc: >
  Bin picking: recognize known parts in a cluttered bin seen by a Kinect facing down and
  report each part's 6D pose. Removes the bin floor (RANSAC), thins the scene to a voxel
  grid and removes outliers, estimates normals, picks keypoints and describes them on scene and models,
  matches descriptors, groups the correspondences into object hypotheses, estimates and
  verifies a pose per hypothesis. Writes per frame a JSON list of detections {model, pose
  (4x4, camera frame, metres), score}, and per-frame pose recall/precision against the
  simulator's truth in scores.jsonl. Swap stages with --set keypoints.cell=ISSKeypoints |
  SIFTKeypoints, describe.cell=SpinImageDescriptors | FPFHDescriptors | PFHDescriptors,
  group.cell=Hough3DGrouping.
args:
  models: {default: "sim:bin_parts", doc: "model database (graphkit models add …) or sim:bin_parts"}
cells:
  kinect:
    cell: KinectSource
    params: {family: bin}  # simulated bins of the simulator's parts by default
  organize:
    cell: OrganizeCloud  # an unorganized cloud scattered into its camera's image
    discard: [layout]  # detections, not labels: nothing to give back per point
  library:
    cell: ModelLibrary
    params: {db: "${models}"}  # --arg models=M.sqlite for your own parts
  floor:
    cell: RemovePlane
  clean:
    cell: StatisticalOutlierRemoval
  voxel:
    cell: VoxelGrid
    params: {leaf: 0.003}  # parts are 5–8 cm with 8 mm walls: keep 3 mm detail
  normals:
    cell: Normals
    params: {k: 15, radius: 0.01}  # local normals: 15 neighbours within 1 cm (3 mm spacing)
  keypoints:
    cell: UniformKeypoints
  describe:
    cell: SHOTDescriptors
    params: {radius: 0.03}  # 3 cm support: about half a part
  match:
    cell: MatchDescriptors
  group:
    cell: GeometricConsistencyGrouping
    params: {size: 0.006, threshold: 4}  # 2 voxels of slack; small parts give few matches
  poses:
    cell: EstimatePoses
  score:
    cell: PoseScore
  write:
    cell: DetectionsJsonWriter
    params: {prefix: "detections/frame_"}  # one folder per output kind
  log:
    cell: JsonLinesWriter
    params: {file: scores.jsonl}  # recall and precision, a line per frame
connections:
  - kinect.cloud -> organize.cloud
  - kinect.frame -> organize.frame
  - organize.cloud -> floor.cloud
  - organize.frame -> [floor.frame, poses.frame]
  - floor.cloud -> voxel.cloud
  - voxel.cloud -> clean.cloud
  - clean.cloud -> normals.cloud
  - normals.cloud -> keypoints.cloud
  - library.models -> [keypoints.models, describe.models, poses.models, score.models]
  - keypoints.features -> describe.features
  - keypoints.model_features -> describe.model_features
  - describe.features -> [match.features, group.features, poses.features]
  - describe.model_features -> [match.model_features, group.model_features, poses.model_features]
  - match.correspondences -> [group.correspondences, poses.correspondences]
  - group.groups -> poses.groups
  - poses.detections -> [write.detections, score.detections]
  - kinect.truth -> score.truth
  - score.metrics -> log.value
