graph: capture
doc: >
  Record Kinect frames as labelled, organized PCD files. By default the simulated Kinect
  renders table-top scenes with ground-truth labels (0 nothing, 1 table, 2.. objects);
  with --set kinect.backend=pcd --set kinect.path=FILE it re-writes recorded frames.
args:
  scenes: {default: 5, doc: "how many simulated scenes"}
cells:
  kinect:
    cell: KinectSource
    params: {scenes: "${scenes}"}  # how many frames to record: --arg scenes=N
    discard: [frame, truth]
  write:
    cell: PcdWriter
    params: {prefix: "clouds/frame_"}  # one folder per output kind
connections:
  - kinect.cloud -> write.cloud
