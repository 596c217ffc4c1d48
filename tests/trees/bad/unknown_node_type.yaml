afi_tree: 1
tree:
  sequnce:
    children:
      - behaviour: CountTicks
