graph: occlusion_boundaries
doc: >
  The first stage of occlusion repair: objects on the table segmented by the table-top
  pipeline (tabletop.yaml, included as 'tabletop', on simulated occlusion scenes), then
  each object's boundary pixels classified in the organized frame as true contour,
  occluded by a nearer surface, or missing data (missing regions grown across to what
  lies beyond). Writes per frame one JSON line with each object's pixel counts per class
  (boundaries.jsonl). The repair itself is not built yet.
outputs:
  boundaries: classify.boundaries
cells:
  tabletop:
    graph: tabletop.yaml
    args: {family: occlusion}
  classify:
    cell: ClassifyBoundaries
    discard: [boundaries]
  log:
    cell: JsonLinesWriter
    params: {file: boundaries.jsonl}
connections:
  - tabletop.cloud -> classify.cloud
  - tabletop.labels -> classify.labels
  - classify.summary -> log.value
