afi_tree: 1
name: baseline
description: The default VLA alone on the simulated Piper (AFI's tree without the intervention branch and field).
plugins:
  robot: {kind: robot, type: sim_piper}
  vla: {kind: vla, type: afi_flow}
  decomposer: {kind: decomposer, type: rule_based}
  kinematics: {kind: kinematics, type: piper}
episode:
  robot: robot
  max_steps: 300
  task: place_carrot
  condition: position
tree:
  sequence:
    name: Baseline
    children:
      - behaviour: ObserveState
      - behaviour: StageTracker
      - selector:
          name: Act
          children:
            - behaviour: ExecuteVLA
              params: {vla: vla, n_action_steps: 8}
