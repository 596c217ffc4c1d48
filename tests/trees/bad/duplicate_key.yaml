afi_tree: 1
tree:
  behaviour: CountTicks
  params: {status: running}
  params: {status: failure}
