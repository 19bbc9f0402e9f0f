# Furniture patterns: parts with attribute ranges, and which parts touch.
# Heights are metres above the floor; lengths are horizontal extents (length ≥ width).
# A part matches when every listed attribute lies in its [min, max] (or is one of a list).
# Score of a (partial) match = sum of the weights of the matched parts / sum of all weights.
patterns:
  table:
    doc: a horizontal top at 0.6–0.9 m on legs or a pedestal reaching the floor
    threshold: 0.5
    parts:
      top:
        weight: 0.5
        required: true
        where: {top: [0.58, 0.95], height: [0.0, 0.12], length: [0.5, 3.0]}
      leg:
        weight: 0.125
        count: 4
        where: {kind: [vertical_stick], bottom: [-0.05, 0.15], top: [0.55, 0.95],
                length: [0.0, 0.15]}
    touch:
      # far legs stand under the unseen part of the top; every leg ends at its underside
      - {between: [top, leg], distance: 0.8, align: [top, bottom, 0.08]}
  table_part_seen:
    doc: a table whose top is seen only in part (a round top from low down, far away,
      cut by the image's edge) - a shorter top, with a leg or pedestal under it
    reports: table
    threshold: 0.6
    parts:
      top:
        weight: 0.5
        required: true
        where: {top: [0.62, 0.95], height: [0.0, 0.06], length: [0.3, 0.5]}
      leg:
        weight: 0.125
        count: 4
        where: {kind: [vertical_stick], bottom: [-0.05, 0.15], top: [0.55, 0.95],
                length: [0.0, 0.15]}
    touch:
      - {between: [top, leg], distance: 0.8, align: [top, bottom, 0.08]}
  chair:
    doc: a seat at 0.38–0.56 m with a back above it and legs below (rear legs may run on
      up into the back)
    threshold: 0.5
    without:  # a solid panel from the floor up to its seat: a box or a cabinet, not legs
      - {near: seat, distance: 0.1, where: {kind: [vertical_plane], bottom: [-0.05, 0.06],
                                            top: [0.3, 0.62], length: [0.25, 3.0]}}
    parts:
      seat:
        weight: 0.3
        where: {top: [0.36, 0.58], height: [0.0, 0.12], length: [0.15, 0.7]}
      back:
        weight: 0.3
        where: {bottom: [0.34, 0.62], top: [0.65, 1.15], height: [0.2, 0.7],
                length: [0.0, 0.7]}
      leg:
        weight: 0.1
        count: 4
        where: {kind: [vertical_stick], bottom: [-0.05, 0.15], top: [0.2, 1.15],
                length: [0.0, 0.12]}
    anchor: [seat, back]
    touch:
      - [seat, back, 0.5]
      - [seat, leg, 0.5]
      - [back, leg, 0.5]
  swivel_chair:
    doc: an office chair - a seat and a back on one central column over a star base
      near the floor (the seat seen edge-on may be missed; the column and base carry it)
    reports: chair
    threshold: 0.55
    without:  # a solid panel from the floor up to its seat: a box or a cabinet, not legs
      - {near: seat, distance: 0.1, where: {kind: [vertical_plane], bottom: [-0.05, 0.06],
                                            top: [0.3, 0.62], length: [0.25, 3.0]}}
    parts:
      seat:
        weight: 0.3
        where: {top: [0.36, 0.62], height: [0.0, 0.15], length: [0.1, 0.7]}
      back:
        weight: 0.3
        where: {bottom: [0.38, 0.8], top: [0.7, 1.25], height: [0.15, 0.75],
                length: [0.0, 0.7]}
      column:
        weight: 0.2
        where: {kind: [vertical_stick, blob], bottom: [-0.02, 0.2], top: [0.25, 0.58],
                length: [0.0, 0.16]}
      base:
        weight: 0.2
        where: {bottom: [-0.03, 0.1], top: [0.0, 0.16], height: [0.0, 0.13],
                length: [0.08, 0.8]}
    anchor: [seat, back, column]
    touch:
      - [seat, back, 0.5]
      - [seat, column, 0.25]
      - [back, column, 0.6]
      - [column, base, 0.15]
      - [seat, base, 0.6]
  armchair:
    doc: an upholstered armchair - a block raised on short feet (its front face starts
      0.07-0.2 m above the floor, flush with the arms' on some), arms at 0.52-0.75 m and
      a thick back to 0.74-1.0 m, above a desk's drawer cabinet (an arm may be its top
      strip; the back seen over an arm may be 0.08 m high)
    reports: chair
    threshold: 0.5
    without:  # a solid panel from the floor up to its seat: a box or a cabinet, not feet
      - {near: seat, distance: 0.1, where: {kind: [vertical_plane], bottom: [-0.05, 0.05],
                                            top: [0.3, 0.62], length: [0.25, 3.0]}}
      # a desk's top over it: a drawer cabinet, not an armchair
      - {near: front, distance: 0.1, where: {kind: [horizontal_plane, horizontal_strip],
                                             top: [0.68, 0.8], length: [0.8, 3.0]}}
      - {near: back, distance: 0.1, where: {kind: [horizontal_plane, horizontal_strip],
                                            top: [0.68, 0.8], length: [0.8, 3.0]}}
      - {near: arm, distance: 0.1, where: {kind: [horizontal_plane, horizontal_strip],
                                           top: [0.68, 0.8], length: [0.8, 3.0]}}
    parts:
      seat:
        weight: 0.2
        where: {top: [0.36, 0.52], height: [0.0, 0.12], length: [0.25, 0.8]}
      front:
        weight: 0.2
        where: {kind: [vertical_plane], bottom: [0.065, 0.2], top: [0.35, 0.76],
                length: [0.2, 0.9]}
      arm:
        weight: 0.15
        count: 2
        where: {kind: [vertical_plane, horizontal_plane, horizontal_strip, blob],
                bottom: [0.065, 0.7], top: [0.52, 0.7], length: [0.1, 0.9]}
      back:
        weight: 0.3
        where: {kind: [vertical_plane, blob], bottom: [0.065, 0.7], top: [0.74, 1.0],
                height: [0.08, 0.95], length: [0.1, 0.9]}
    anchor: [back, front, seat]
    touch:
      - [back, front, 0.6]
      - [seat, front, 0.3]
      - [back, arm, 0.6]
      - [front, arm, 0.65]
      - [seat, arm, 0.4]
      - [back, seat, 0.6]
  armchair_rear:
    doc: an upholstered armchair seen from behind - one panel (its back and arms flush)
      raised 0.065-0.2 m on short feet, up to 0.68-1.0 m, with the feet below it
    reports: chair
    joins: [armchair]  # its rear and its front, seen at a corner: one armchair
    threshold: 0.6
    parts:
      rear:
        weight: 0.4
        required: true
        where: {kind: [vertical_plane], bottom: [0.065, 0.2], top: [0.68, 1.0],
                length: [0.5, 0.95]}
      foot:
        weight: 0.15
        count: 2
        where: {kind: [vertical_stick, blob], bottom: [-0.03, 0.06], top: [0.05, 0.15],
                length: [0.0, 0.12]}
      arm:
        weight: 0.1
        count: 2
        where: {kind: [horizontal_strip, horizontal_plane, blob, vertical_stick],
                bottom: [0.4, 0.7], top: [0.55, 0.75], length: [0.0, 0.9]}
    touch:
      - [rear, foot, 0.15]
      - [rear, arm, 0.3]
  stool:
    doc: a small round seat (at most 0.38 m across) at 0.42-0.68 m on three or four
      legs, with no back
    reports: stool
    threshold: 0.5
    without:  # a part rising from below the seat past 0.8 m beside it: a back, a chair
      - {near: seat, distance: 0.15, where: {bottom: [0.0, 0.75], top: [0.8, 1.3],
                                             height: [0.2, 1.3]}}
    parts:
      seat:
        weight: 0.4
        required: true
        where: {top: [0.42, 0.68], height: [0.0, 0.1], length: [0.15, 0.38]}
      leg:
        weight: 0.15
        count: 4
        where: {kind: [vertical_stick], bottom: [-0.05, 0.15], top: [0.3, 0.8],
                length: [0.0, 0.1]}
    touch:
      # every leg ends at the seat's underside (a chair's rear leg runs on into its back)
      - {between: [seat, leg], distance: 0.3, align: [top, bottom, 0.08]}
  column_stool:
    doc: a small round seat at 0.42-0.68 m on a column over a disc on the floor
    reports: stool
    threshold: 0.5
    without:  # a part rising from below the seat past 0.8 m beside it: a back, a chair
      - {near: seat, distance: 0.15, where: {bottom: [0.0, 0.75], top: [0.8, 1.3],
                                             height: [0.2, 1.3]}}
    parts:
      seat:
        weight: 0.4
        required: true
        where: {top: [0.42, 0.68], height: [0.0, 0.1], length: [0.15, 0.38]}
      column:
        weight: 0.3
        where: {kind: [vertical_stick, blob], bottom: [-0.02, 0.12], top: [0.3, 0.8],
                length: [0.0, 0.12]}
      base:
        weight: 0.3
        where: {bottom: [-0.03, 0.05], top: [0.0, 0.08], height: [0.0, 0.08],
                length: [0.2, 0.55]}
    touch:
      - [seat, column, 0.2]
      - [column, base, 0.15]
      - [seat, base, 0.8]
  shelf:
    doc: two or more horizontal boards one above the other, joined by vertical sides
    threshold: 0.6
    parts:
      board:
        weight: 0.2
        count: 4
        where: {height: [0.0, 0.12], length: [0.4, 2.5], top: [0.05, 2.2]}
      side:
        weight: 0.2
        count: 2
        where: {height: [0.8, 2.5], bottom: [-0.05, 0.2]}
    anchor: [side]
    touch:
      - [board, side]
