cells:
  counter:
    cell: Countr
  show:
    cell: Print
connections:
  - counter.count -> show.value
