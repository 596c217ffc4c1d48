afi_tree: 1
tree:
  sequence:
    children:
      - behaviour: CountTicks
     - behaviour: CountTicks
