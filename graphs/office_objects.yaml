graph: office_objects
doc: >
  Office furniture from its parts, as a TurtleBot-height Kinect sees it. Planar regions
  by the range-image method (swap in RansacPlanes with --set planes.cell=RansacPlanes),
  the floor removed by gravity from the sensor pose and walls as large vertical planes;
  the rest split into parts (planar regions, vertical sticks, horizontal strips, blobs),
  each described against gravity; the part graph matched against the table, chair
  (four-legged, swivel, arm), stool and shelf patterns (--set recognize.patterns=FILE for
  your own). Works on a half-resolution image (an unorganized cloud is scattered back into
  its camera's image first). Writes per frame a JSON list of objects with class, score,
  parts and box.
outputs:
  objects: recognize.objects
  parts: parts.parts
  truth: kinect.truth
cells:
  kinect:
    cell: KinectSource
    params: {family: office}  # simulated office scenes by default
    discard: [truth]
  organize:
    cell: OrganizeCloud  # an unorganized cloud scattered into its camera's image
    discard: [layout]  # no labels to give back per input point
  half:
    cell: OrganizedDownsample  # stride 2: furniture needs no full resolution
  smooth:
    cell: DepthSmoothing
  planes:
    cell: RangeImagePlanes
  structure:
    cell: RemoveStructure
  parts:
    cell: ExtractParts
    params:
      size_depth: 2.5  # beyond 2.5 m the smallest part is an area, not 15 points: a far
                       # chair's legs (office 7000, 7100, office_wide 7000, 8000, 7500,
                       # 8500, 6000, 5000, 5500)
  recognize:
    cell: RecognizeFurniture
  write_objects:
    cell: ObjectsJsonWriter
    params: {prefix: "objects/frame_"}  # one folder per output kind
connections:
  - kinect.cloud -> organize.cloud
  - kinect.frame -> organize.frame
  - organize.cloud -> half.cloud
  - organize.frame -> structure.frame
  - half.cloud -> smooth.cloud
  - smooth.cloud -> [planes.cloud, structure.cloud, parts.cloud]
  - planes.planes -> [structure.planes, parts.planes]
  - structure.structure -> parts.structure
  - parts.parts -> recognize.parts
  - recognize.objects -> write_objects.objects
