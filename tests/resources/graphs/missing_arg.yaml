args:
  limit: {doc: "how far to count (required)"}
cells:
  counter:
    cell: Counter
    params: {stop: "${limit}"}
  show:
    cell: Print
connections:
  - counter.count -> show.value
