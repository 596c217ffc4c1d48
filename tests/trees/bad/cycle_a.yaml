afi_tree: 1
include:
  other: cycle_b.yaml
tree:
  subtree: other
