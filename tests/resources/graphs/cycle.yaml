cells:
  first:
    cell: Passthrough
  second:
    cell: Passthrough
  third:
    cell: Passthrough
connections:
  - first.value -> second.value
  - second.value -> third.value
  - third.value -> first.value
