graph: tabletop_eval
doc: >
  The table-top pipeline (tabletop.yaml, included as 'tabletop') scored frame by frame
  against the simulator's ground truth: overlap P/R/F and f75 per frame in
  scores.jsonl, and as 'metrics' for graphkit compare. Reach the pipeline's cells as
  tabletop/<id>, e.g. --set tabletop/segment.min_size=40 or
  --set tabletop/kinect.scenes=10.
cells:
  tabletop:
    graph: tabletop.yaml
  score:
    cell: SegmentationScore
  log:
    cell: JsonLinesWriter
    params: {file: scores.jsonl}  # the per-frame scores, a line per frame
connections:
  - tabletop.labels -> score.labels
  - tabletop.truth -> score.truth
  - score.metrics -> log.value
