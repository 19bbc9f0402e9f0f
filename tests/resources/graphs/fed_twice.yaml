cells:
  a:
    cell: Counter
  b:
    cell: Counter
  show:
    cell: Print
connections:
  - a.count -> show.value
  - b.count -> show.value
