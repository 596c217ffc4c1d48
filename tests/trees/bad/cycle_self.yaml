afi_tree: 1
include:
  me: cycle_self
tree:
  subtree: me
