afi_tree: 2
tree:
  behaviour: CountTicks
