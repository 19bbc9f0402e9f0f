graph: bin_picking_ppf
doc: >
  Bin picking by point-pair-feature voting (Drost et al. 2010) instead of keypoints and
  local descriptors. The scene is cropped to the bin's interior (CropBox in the world
  frame: the simulator's bin, 0.40 x 0.30 m at the world origin, 5 mm in from its walls;
  set crop.min / crop.max for another bin; a frame with no camera pose is cropped to the
  bin FindBin finds in its depth image), its floor removed (RANSAC, 6 mm: a flat part
  is 8 mm thick), thinned and cleaned as in bin_picking.yaml; then the PPF stages of
  ppf_poses.yaml (voting, flat faces, screening, ICP and verification, cues, the learned
  acceptance of the model database, the choice). Writes detections and per-frame pose
  recall/precision as bin_picking.yaml does.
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
  bin:
    cell: FindBin  # a frame with no camera pose (a recording) is posed in the bin found
    discard: [bin]  # the bin itself: for taps and viewers
  crop:
    cell: CropBox
    # the simulated bin's interior (0.40 × 0.30 m at the world origin) less 5 mm: its
    # walls out, so voting pairs part with part (world frame); without a camera pose,
    # the interior FindBin found replaces it
    params: {min: [-0.195, -0.145, -0.05], max: [0.195, 0.145, 0.3]}
  floor:
    cell: RemovePlane
    params: {threshold: 0.006}  # the floor within 6 mm: a flat bracket is 8 mm thick
  voxel:
    cell: VoxelGrid
    params: {leaf: 0.003}  # parts are 5–8 cm with 8 mm walls: keep 3 mm detail
  clean:
    cell: StatisticalOutlierRemoval
  normals:
    cell: Normals
    params: {k: 30, radius: 0.015}  # smooth normals for the pair features, 1.5 cm
  poses:
    graph: ppf_poses.yaml  # the PPF stages (voting … selection), each a cell
  write:  # (declared before score: the detections are written first)
    cell: DetectionsJsonWriter
    params: {prefix: "detections/frame_"}  # one folder per output kind
  score:
    cell: PoseScore
  log:
    cell: JsonLinesWriter
    params: {file: scores.jsonl}  # recall and precision, a line per frame
connections:
  - kinect.cloud -> organize.cloud
  - kinect.frame -> organize.frame
  - organize.cloud -> [bin.cloud, crop.cloud]
  - organize.frame -> bin.frame
  - bin.frame -> [crop.frame, floor.frame, poses.frame]
  - bin.box -> crop.box
  - crop.cloud -> floor.cloud
  - floor.cloud -> voxel.cloud
  - voxel.cloud -> clean.cloud
  - clean.cloud -> normals.cloud
  - normals.cloud -> poses.cloud
  - library.models -> [poses.models, score.models]
  - poses.detections -> [write.detections, score.detections]
  - kinect.truth -> score.truth
  - score.metrics -> log.value
