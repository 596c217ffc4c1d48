afi_tree: 1
plugins:
  vla: {kind: vla}
