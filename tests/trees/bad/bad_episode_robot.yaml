afi_tree: 1
plugins:
  arm: {kind: robot, type: fake_robot}
episode:
  robot: rbot
tree:
  behaviour: CountTicks
