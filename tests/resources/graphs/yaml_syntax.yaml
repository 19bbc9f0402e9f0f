cells:
  counter:
    cell: Counter
      params: {stop: 3}
