afi_tree: 1
include:
  intervene: no_such_file.yaml
tree:
  subtree: intervene
