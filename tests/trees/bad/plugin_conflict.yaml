afi_tree: 1
include:
  part: plugin_conflict_part.yaml
plugins:
  vla: {kind: vla, type: fake_vla, params: {noise_std: 1.5}}
tree:
  subtree: part
