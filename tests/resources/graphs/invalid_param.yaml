cells:
  counter:
    cell: Counter
  every:
    cell: EveryN
    params:
      n: 0
      ofset: 1
  show:
    cell: Print
connections:
  - counter.count -> every.value
  - every.value -> show.value
