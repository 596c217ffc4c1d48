afi_tree: 1
plugins:
  policy: {kind: vla, type: fake_vla}
tree:
  behaviour: UsePlugins
  name: Needs a VLA
