cells:
  evil:
    cell: "os:system"
