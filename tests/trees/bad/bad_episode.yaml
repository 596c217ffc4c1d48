afi_tree: 1
plugins:
  arm: {kind: robot, type: fake_robot}
episode:
  robot: rbot
  max_step: 100
tree:
  behaviour: CountTicks
