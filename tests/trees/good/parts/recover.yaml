afi_tree: 1
plugins:
  obstacles: {kind: subfield, type: fake_obstacles}
tree:
  behaviour: UsePlugins
  name: Recover
  params: {vla: vla, subfields: {obstacles: 0.5}}
