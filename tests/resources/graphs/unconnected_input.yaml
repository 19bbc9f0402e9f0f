cells:
  counter:
    cell: Counter
    discard: [count]
  show:
    cell: Print
