afi_tree: 1
plugins:
  - vla
tree:
  sequence:
    children:
      behaviour: CountTicks
