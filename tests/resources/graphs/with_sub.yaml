graph: with-sub
args:
  limit: 6
cells:
  counter:
    cell: Counter
    params: {stop: "${limit}"}
  thin:
    graph: sub_every.yaml
    args: {n: 3}
  show:
    cell: Print
    params: {format: "{value}"}
connections:
  - counter.count -> thin.value
  - thin.value -> show.value
