doc: >
  Poses of known parts in a scene by point-pair-feature voting (Drost et al. 2010), in
  stages that can each be tapped, traced and swapped: the scene indexed once; pose
  candidates from the voting and from flat faces laid on planar patches; screened on
  the depth image; refined by ICP and verified; the silhouette and colour cues; the
  acceptance (trees trained on simulated bins of the model database's parts, or the
  verification score); the greedy choice of a consistent set. Included by
  bin_picking_ppf.yaml as its 'poses' cell.
inputs:
  cloud: index.cloud
  frame: index.frame
  models: [vote.models, flat.models, screen.models, refine.models, cues.models,
           accept.models]
outputs:
  detections: select.detections
cells:
  index:
    cell: IndexScene
  vote:
    cell: PPFVoting
  flat:
    cell: FlatFacePoses
  screen:
    cell: ScreenPoses
  refine:
    cell: RefinePoses
  cues:
    cell: PoseCues
  accept:
    cell: AcceptPoses
  select:
    cell: SelectPoses
connections:
  - index.scene -> [vote.scene, flat.scene, screen.scene, refine.scene, cues.scene]
  - vote.hypotheses -> screen.proposed
  - flat.hypotheses -> screen.flat
  - screen.hypotheses -> refine.hypotheses
  - refine.hypotheses -> cues.hypotheses
  - cues.hypotheses -> accept.hypotheses
  - accept.hypotheses -> select.hypotheses
