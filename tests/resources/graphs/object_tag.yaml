cells:
  evil:
    cell: !!python/object/apply:os.system ["echo pwned"]
