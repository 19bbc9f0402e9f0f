graph: bin_picking_ppf
doc: >
  Bin picking by point-pair-feature voting (Drost et al. 2010) instead of keypoints and
  local descriptors: the same scene filtering as bin_picking.yaml, then PPFPoses (votes,
  pose clusters, ICP, verification against the depth image). Writes detections and
  per-frame pose recall/precision as bin_picking.yaml does.
args:
  models: {default: "sim:bin_parts", doc: "model database (graphkit models add …) or sim:bin_parts"}
cells:
  kinect:
    cell: KinectSource
    params: {family: bin}
  library:
    cell: ModelLibrary
    params: {db: "${models}"}
  floor:
    cell: RemovePlane
  voxel:
    cell: VoxelGrid
    params: {leaf: 0.003}
  clean:
    cell: StatisticalOutlierRemoval
  normals:
    cell: Normals
    params: {k: 15, radius: 0.01}
  poses:
    cell: PPFPoses
  score:
    cell: PoseScore
  write:
    cell: DetectionsJsonWriter
    params: {prefix: "detections/frame_"}
  log:
    cell: JsonLinesWriter
    params: {file: scores.jsonl}
connections:
  - kinect.cloud -> floor.cloud
  - kinect.frame -> [floor.frame, poses.frame]
  - floor.cloud -> voxel.cloud
  - voxel.cloud -> clean.cloud
  - clean.cloud -> normals.cloud
  - normals.cloud -> poses.cloud
  - library.models -> [poses.models, score.models]
  - poses.detections -> [write.detections, score.detections]
  - kinect.truth -> score.truth
  - score.metrics -> log.value
