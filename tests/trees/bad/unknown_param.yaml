afi_tree: 1
tree:
  selector:
    children:
      - behaviour: CountTicks
        params:
          statsu: running
