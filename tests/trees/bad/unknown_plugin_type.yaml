afi_tree: 1
plugins:
  vla:
    kind: vla
    type: fake_vl
tree:
  behaviour: CountTicks
