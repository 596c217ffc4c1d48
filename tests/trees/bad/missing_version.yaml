name: no version
tree:
  behaviour: CountTicks
