afi_tree: 1
include:
  back: cycle_a.yaml
tree:
  sequence:
    children:
      - subtree: back
