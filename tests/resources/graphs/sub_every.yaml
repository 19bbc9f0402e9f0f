graph: every-other
doc: Pass every n-th value on, through a named junction.
args:
  n: 2
inputs:
  value: pick.value
outputs:
  value: junction.value
cells:
  pick:
    cell: EveryN
    params: {n: "${n}"}
  junction:
    cell: Passthrough
connections:
  - pick.value -> junction.value
