graph: hello
doc: The smallest real graph - count to a limit and print each number.
args:
  limit: {default: 5, doc: "how many numbers to print"}
cells:
  counter:
    cell: Counter
    params: {stop: "${limit}"}
  show:
    cell: Print
    params: {format: "frame {frame}: count = {value}"}
connections:
  - counter.count -> show.value
