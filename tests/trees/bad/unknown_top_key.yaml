afi_tree: 1
plugin:
  vla: {kind: vla, type: fake_vla}
tree:
  behaviour: CountTicks
