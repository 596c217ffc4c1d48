afi_tree: 1
plugins:
  vla: {kind: vla, type: fake_vla, params: {noise_std: 1.0}}
tree:
  behaviour: UsePlugins
