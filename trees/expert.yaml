afi_tree: 1
name: expert
description: The simulator's privileged scripted expert (reads object poses) driving the Piper like a policy.
plugins:
  robot: {kind: robot, type: sim_piper}
  expert: {kind: vla, type: sim_expert}
episode:
  robot: robot
  max_steps: 300
  task: place_carrot
  condition: id
tree:
  behaviour: ExecuteVLA
  name: Expert
  params: {vla: expert, n_action_steps: 8}
