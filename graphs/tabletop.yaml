graph: tabletop
doc: >
  Table-top segmentation and recognition (ORK's Tabletop). Finds the supporting plane,
  extracts what stands on it inside its hull, splits it into objects at depth
  discontinuities and concave creases into surface parts (segment.labels), groups the
  parts into objects (objects.labels: a mug's inside and handle join its body),
  describes each object (centroid, upright box,
  best primitive) and recognizes it against upright models. Works on a half-resolution
  image (stride 2) and writes full-resolution labels. An unorganized cloud (a camera's
  back-projection with its missing points dropped, in any order) is scattered back into
  its image first ('organize'), and its labels come back one per input point. Writes per
  frame a PCD with a label field (0 nothing, 1 plane, 2.. objects; organized as the
  input) and a JSON list of objects.
  With frames > 1 (--arg frames=N, and kinect.frames_per_scene=N on the simulator),
  'capture' fuses the last N frames of a view, registered by ICP, into the current one.
  Included by tabletop_eval.yaml, which scores the labels against the truth.
args:
  family: tabletop
  frames: 1
  backend: {default: sim, doc: "KinectSource backend (ros2: live ROS 2 topics)"}
  write_every: {default: 1, doc: "write the label PCDs and object JSONs every Nth frame (0: none)"}
outputs:
  labels: restore.labels
  image_labels: full_labels.labels  # the labels of the organized image, as 'organized'
  organized: organize.cloud  # the input, organized
  truth: kinect.truth
  cloud: kinect.cloud
  plane: plane.plane
  frame: kinect.frame
  objects: describe.objects
  detections: recognize.detections
cells:
  kinect:
    cell: KinectSource
    params: {family: "${family}", backend: "${backend}"}  # --arg family=occlusion …
    discard: [truth]
  organize:
    cell: OrganizeCloud  # an unorganized cloud scattered into its camera's image
  capture:
    cell: AccumulateFrames
    params: {frames: "${frames}"}  # 1 (the default argument): each frame alone
    discard: [frames]
  half:
    cell: OrganizedDownsample  # stride 2: a quarter of the pixels, labels upsampled back
  normals:
    cell: OrganizedNormals
    params:
      step: 2  # tangents across 2 px of the half image: 4 px of the sensor's, past its
               # disparity steps
  plane:
    cell: SupportPlane
  prism:
    cell: PrismExtraction
  segment:
    cell: OrganizedObjectSegmentation
    params:
      curvature: 40.0   # only sharp concave creases cut, not the bends of curved objects
      crease_step: 1    # half-image pixels are 2 sensor pixels: test the crease at 1
      depth_jump: 0.01  # a 1 % depth step separates surfaces at jump_depth (7.5 mm, and
                        # as many mm nearer: tabletop_wide 4000..4079) …
      jump_depth: 0.75  # … and grows with depth² beyond, as the Kinect's noise does
      max_jump: 0.02    # … up to 2 % of the depth (from 1.5 m): objects far away stay
                        # apart (chosen on occlusion_wide seeds 1000..1079)
      slope_ratio: 3.0  # a step is a break only if 3× the steps beside it: the steep
                        # flank of a distant cylinder changes depth evenly
      regrow: 64        # cut pixels rejoin the nearest part on their own surface,
                        # grown until nothing changes (at most 64 px: tabletop_wide
                        # seeds 4000..4079 and tabletop 1000..1079)
      size_depth: 1.5   # beyond 1.5 m the smallest object is an area, not 60 px: far
                        # objects shrink with depth² (chosen on occlusion_wide seeds 1000..1039)
  objects:
    cell: MergeParts
    params:
      same_colour: 0.04  # parts of one colour that touch, or that something in front
                         # splits, are one object (occlusion_wide seeds 1000..1039)
      level_split: 0.015 # a part with two level tops 1.5 cm apart is a box on a box
                         # (tabletop_wide seeds 4000..4079, tabletop 1000..1079)
      colour_split: 0.2  # a part of two flat colours, each one region, is two plain
                         # objects flush in a row (tabletop_wide 4000..4079, tabletop
                         # 1000..1079; never fires on the real scenes' printed objects)
      floor_least: 5     # an island of plane pixels of 5 or more within a part's
                         # footprint is its floor: a bowl's (tabletop_wide 4000..4079)
  full_labels:
    cell: UpsampleLabels
  describe:
    cell: DescribeObjects
  recognize:
    cell: RecognizeUpright
  restore:
    cell: RestoreLayout  # labels per input point for an unorganized cloud
  labelled:
    cell: AttachLabels
  write_labels:
    cell: PcdWriter
    params: {prefix: "labels/frame_", every: "${write_every}"}  # a folder per kind
  write_objects:
    cell: ObjectsJsonWriter
    params: {prefix: "objects/frame_", every: "${write_every}"}
connections:
  - kinect.cloud -> [organize.cloud, restore.original]
  - kinect.frame -> organize.frame
  - organize.cloud -> capture.cloud
  - organize.frame -> plane.frame
  - organize.layout -> restore.layout
  - capture.cloud -> [half.cloud, full_labels.cloud, restore.cloud]
  - half.cloud -> normals.cloud
  - normals.cloud -> [plane.cloud, prism.cloud, segment.cloud, objects.cloud, describe.cloud]
  - plane.plane -> [prism.plane, segment.plane, objects.plane, describe.plane]
  - prism.mask -> segment.mask
  - segment.labels -> objects.labels
  - objects.labels -> [full_labels.labels, describe.labels]
  - full_labels.labels -> restore.labels
  - restore.labels -> labelled.labels
  - restore.cloud -> labelled.cloud
  - describe.objects -> [recognize.objects, write_objects.objects]
  - recognize.detections -> write_objects.detections
  - labelled.cloud -> write_labels.cloud
