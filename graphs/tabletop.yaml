graph: tabletop
doc: >
  Table-top segmentation and recognition (ORK's Tabletop). Finds the supporting plane,
  extracts what stands on it inside its hull, splits it into objects at depth
  discontinuities and concave creases into surface parts (segment.labels), groups the
  parts into objects (objects.labels: a mug's inside and handle join its body),
  describes each object (centroid, upright box,
  best primitive) and recognizes it against upright models. Works on a half-resolution
  image (stride 2) and writes full-resolution labels. Writes per frame an organized PCD
  with a label field (0 nothing, 1 plane, 2.. objects) and a JSON list of objects.
  With frames > 1 (--arg frames=N, and kinect.frames_per_scene=N on the simulator),
  'capture' fuses the last N frames of a view, registered by ICP, into the current one.
  Included by tabletop_eval.yaml, which scores the labels against the truth.
args:
  family: tabletop
  frames: 1
outputs:
  labels: full_labels.labels
  truth: kinect.truth
  cloud: kinect.cloud
  plane: plane.plane
cells:
  kinect:
    cell: KinectSource
    params: {family: "${family}"}
    discard: [truth]
  capture:
    cell: AccumulateFrames
    params: {frames: "${frames}"}
    discard: [frames]
  half:
    cell: OrganizedDownsample
    params: {stride: 2}
  normals:
    cell: OrganizedNormals
    params: {step: 2, smooth: 1}
  plane:
    cell: SupportPlane
  prism:
    cell: PrismExtraction
  segment:
    cell: OrganizedObjectSegmentation
    params: {curvature: 40.0, crease_step: 1, depth_jump: 0.01, jump_depth: 0.75, slope_ratio: 3.0,
             min_size: 60, regrow: 4,
             cut_dilation: 1}
  objects:
    cell: MergeParts
  full_labels:
    cell: UpsampleLabels
  describe:
    cell: DescribeObjects
  recognize:
    cell: RecognizeUpright
  labelled:
    cell: AttachLabels
  write_labels:
    cell: PcdWriter
    params: {prefix: "labels/frame_"}
  write_objects:
    cell: ObjectsJsonWriter
    params: {prefix: "objects/frame_"}
connections:
  - kinect.cloud -> capture.cloud
  - capture.cloud -> [half.cloud, full_labels.cloud, labelled.cloud]
  - kinect.frame -> plane.frame
  - half.cloud -> normals.cloud
  - normals.cloud -> [plane.cloud, prism.cloud, segment.cloud, objects.cloud, describe.cloud]
  - plane.plane -> [prism.plane, segment.plane, objects.plane, describe.plane]
  - prism.mask -> segment.mask
  - segment.labels -> objects.labels
  - objects.labels -> [full_labels.labels, describe.labels]
  - full_labels.labels -> labelled.labels
  - describe.objects -> [recognize.objects, write_objects.objects]
  - recognize.detections -> write_objects.detections
  - labelled.cloud -> write_labels.cloud
