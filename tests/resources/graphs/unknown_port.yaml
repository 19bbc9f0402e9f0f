cells:
  counter:
    cell: Counter
  show:
    cell: Print
connections:
  - counter.cont -> show.value
