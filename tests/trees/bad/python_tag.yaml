afi_tree: 1
tree:
  behaviour: !!python/object/apply:os.system ["echo owned"]
