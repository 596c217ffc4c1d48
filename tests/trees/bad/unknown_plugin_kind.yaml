afi_tree: 1
plugins:
  vla: {kind: vl, type: fake_vla}
tree:
  behaviour: CountTicks
