cells:
  counter:
    cell: Counter
  gate:
    cell: Gate
  show:
    cell: Print
connections:
  - counter.count -> gate.value
  - counter.count -> gate.open
  - gate.value -> show.value
