afi_tree: 1
name: composed
include:
  intervene: parts/intervene.yaml
plugins:
  vla: {kind: vla, type: fake_vla}
tree:
  selector:
    name: Root
    children:
      - subtree: intervene
      - subtree: parts/recover
        name: Recover by path
      - behaviour: CountTicks
        name: Drive
