cells:
  counter:
    cell: Counter
    params: {step: 0}
  show:
    cell: Prnt
  gate:
    cell: Gate
connections:
  - counter.count -> gate.open
  - counter.count -> gate.vale
