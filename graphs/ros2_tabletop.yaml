graph: ros2_tabletop
doc: >
  The table-top pipeline (tabletop.yaml, included as 'tabletop') live on a ROS 2 robot:
  subscribes to a Kinect's PointCloud2 (/camera/depth/points, best effort) over Zenoh as
  rmw_zenoh does, segments and recognizes the objects on the table, and publishes the
  labelled cloud (~/labels, a PointCloud2 with a label field), the objects as
  vision_msgs/Detection3DArray (~/detections) and as boxes and names for RViz and
  Foxglove (~/markers, a MarkerArray), each stamped as the cloud it came from. Writes no
  files unless --arg write_every=N. Run with --live (until Ctrl-C, the oldest frames
  dropped when it falls behind); a Zenoh router (rmw_zenohd) on localhost:7447 connects it
  to the robot.
args:
  write_every: {default: 0, doc: "also write labels and objects every Nth frame"}
cells:
  tabletop:
    graph: tabletop.yaml
    args: {backend: ros2, write_every: "${write_every}"}
  labels:
    cell: PublishCloud
  detections:
    cell: PublishDetections
  markers:
    cell: PublishMarkers
connections:
  - tabletop.cloud -> labels.cloud
  - tabletop.labels -> labels.labels
  - tabletop.frame -> [labels.frame, detections.frame, markers.frame]
  - tabletop.objects -> [detections.objects, markers.objects]
  - tabletop.detections -> [detections.detections, markers.detections]
