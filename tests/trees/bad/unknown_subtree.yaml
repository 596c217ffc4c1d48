afi_tree: 1
include:
  intervene: ../good/parts/intervene.yaml
tree:
  subtree: intervne
