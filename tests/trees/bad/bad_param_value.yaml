afi_tree: 1
tree:
  sequence:
    children:
      - behaviour: Checked
        name: Near
        params: {radius_m: -0.5}
