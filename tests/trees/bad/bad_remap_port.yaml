afi_tree: 1
tree:
  sequence:
    children:
      - behaviour: WriteValue
        remap: {ot: /test/wire}
