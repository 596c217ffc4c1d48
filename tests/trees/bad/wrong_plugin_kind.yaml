afi_tree: 1
plugins:
  vla: {kind: vla, type: fake_vla}
  target: {kind: subfield, type: fake_target}
tree:
  behaviour: UsePlugins
  params: {vla: target}
