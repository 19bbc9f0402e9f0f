graph: occlusion_repair
doc: >
  Occlusion repair, first version. Objects on the table segmented by the table-top
  pipeline (tabletop.yaml, included as 'tabletop', on simulated occlusion scenes; an
  unorganized cloud is scattered back into its camera's image there); each
  object's boundary pixels classified in the organized frame as true contour, occluded by
  a nearer surface, or missing data (missing regions grown across to what lies beyond);
  each object completed with an upright primitive (box, cylinder, sphere) standing on the
  support plane, kept only where the depth image does not contradict it (nothing is added
  where the sensor saw through) and only behind the object's occluded and missing
  boundaries and its own far side (nothing behind a true contour); each object's points
  and completion meshed (ball pivoting; --set mesh.method=poisson or marching_cubes), the
  mesh made valid (finite, no degenerate or duplicate triangles, no surface its points do
  not support, oriented), holes found as boundary loops, those up to 100 edges filled
  and faired. Writes per frame per object a
  PLY of its points (the added ones red) and of its mesh, a JSON report (prior, area
  added, boundary pixels per class, holes), and boundaries.jsonl.
args:
  frames: {default: 1, doc: "frames of each view fused before segmenting (AccumulateFrames; set kinect.frames_per_scene on the simulator)"}
outputs:
  boundaries: classify.boundaries
  completions: complete.completions
cells:
  tabletop:
    graph: tabletop.yaml
    args: {family: occlusion, frames: "${frames}"}
  classify:
    cell: ClassifyBoundaries
  complete:
    cell: CompleteObjects
  mesh:
    cell: MeshObjects
  write:
    cell: CompletionWriter
  log:
    cell: JsonLinesWriter
    params: {file: boundaries.jsonl}  # the boundary counts, a line per frame
connections:
  - tabletop.organized -> [classify.cloud, complete.cloud, write.cloud]
  - tabletop.image_labels -> [classify.labels, complete.labels, write.labels]
  - tabletop.plane -> complete.plane
  - classify.summary -> [complete.boundaries, log.value]
  - classify.boundaries -> complete.classes
  - complete.completions -> [write.completions, mesh.completions]
  - tabletop.organized -> mesh.cloud
  - tabletop.image_labels -> mesh.labels
  - mesh.meshes -> write.meshes
  - complete.report -> write.report
