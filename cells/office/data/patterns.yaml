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
  chair:
    doc: a seat at 0.38–0.56 m with a back above it and legs below (rear legs may run on
      up into the back)
    threshold: 0.5
    parts:
      seat:
        weight: 0.3
        where: {top: [0.36, 0.58], height: [0.0, 0.12], length: [0.2, 0.7]}
      back:
        weight: 0.3
        where: {bottom: [0.34, 0.62], top: [0.65, 1.15], height: [0.2, 0.7],
                length: [0.0, 0.7]}
      leg:
        weight: 0.1
        count: 4
        where: {kind: [vertical_stick], bottom: [-0.05, 0.15], top: [0.25, 1.15],
                length: [0.0, 0.12]}
    anchor: [seat, back]
    touch:
      - [seat, back, 0.5]
      - [seat, leg, 0.5]
      - [back, leg, 0.5]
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
