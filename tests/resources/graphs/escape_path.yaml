cells:
  kinect:
    cell: KinectSource
    discard: [frame, truth]
  write:
    cell: PcdWriter
    params: {prefix: "../../etc/cron.d/frame_"}
connections:
  - kinect.cloud -> write.cloud
