afi_tree: 1
name: afi
description: AFI around the default VLA on the simulated Piper (the main job of `afi run`).
include:
  sense: afi_sense.yaml
  intervene: afi_intervention.yaml
plugins:
  vla: {kind: vla, type: afi_flow}
episode: {robot: robot, max_steps: 300, task: place_carrot, condition: position}
tree:
  sequence:
    name: AFI
    children:
      - subtree: sense
      - selector:
          name: Act
          children:
            - subtree: intervene
            - behaviour: ExecuteVLA
              params: {vla: vla, n_action_steps: 8}
