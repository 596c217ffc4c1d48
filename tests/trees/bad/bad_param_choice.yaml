afi_tree: 1
tree:
  sequence:
    children:
      - behaviour: Checked
        params:
          radius_m: far
          mode: fsat
