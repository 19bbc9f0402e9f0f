args:
  limit: 3
cells:
  counter:
    cell: Counter
    params: {stop: "${limt}"}
  show:
    cell: Print
connections:
  - counter.count -> show.value
