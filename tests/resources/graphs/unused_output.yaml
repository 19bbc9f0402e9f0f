cells:
  counter:
    cell: Counter
    params: {stop: 2}
  tee:
    cell: Passthrough
connections:
  - counter.count -> tee.value
