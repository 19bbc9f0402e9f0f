graph: occlusion_repair
doc: >
  Occlusion repair, first version. Objects on the table segmented by the table-top
  pipeline (tabletop.yaml, included as 'tabletop', on simulated occlusion scenes); each
  object's boundary pixels classified in the organized frame as true contour, occluded by
  a nearer surface, or missing data (missing regions grown across to what lies beyond);
  each object completed with an upright primitive (box, cylinder, sphere) standing on the
  support plane, kept only where the depth image does not contradict it (nothing is added
  where the sensor saw through). Writes per frame one PLY per object (its points, the
  added ones red) and a JSON report (prior, area added, boundary pixels per class), and
  boundaries.jsonl. Not built yet: MLS smoothing, meshing and hole filling.
outputs:
  boundaries: classify.boundaries
  completions: complete.completions
cells:
  tabletop:
    graph: tabletop.yaml
    args: {family: occlusion}
  classify:
    cell: ClassifyBoundaries
    discard: [boundaries]
  complete:
    cell: CompleteObjects
  write:
    cell: CompletionWriter
  log:
    cell: JsonLinesWriter
    params: {file: boundaries.jsonl}
connections:
  - tabletop.cloud -> [classify.cloud, complete.cloud, write.cloud]
  - tabletop.labels -> [classify.labels, complete.labels, write.labels]
  - tabletop.plane -> complete.plane
  - classify.summary -> [complete.boundaries, log.value]
  - complete.completions -> write.completions
  - complete.report -> write.report
