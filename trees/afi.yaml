afi_tree: 1
name: afi
description: AFI around the default VLA on the simulated Piper (the main job of `afi run`).
include:
  intervene: afi_intervention.yaml
plugins:
  robot: {kind: robot, type: sim_piper}
  vla: {kind: vla, type: afi_flow}
  perception: {kind: perception, type: sim_segmentation}
  decomposer: {kind: decomposer, type: rule_based}
  kinematics: {kind: kinematics, type: piper}
  target: {kind: subfield, type: target_guidance}
  obstacles: {kind: subfield, type: obstacle_avoidance}
  avoid: {kind: subfield, type: avoid_region}
episode:
  robot: robot
  max_steps: 300
  task: place_carrot
  condition: position
tree:
  sequence:
    name: AFI
    children:
      - behaviour: ObserveState
      - behaviour: StageTracker
      - behaviour: UpdateSAF
        params: {rate_hz: 2.0, resolution: 64, subfields: {target: 1.0, obstacles: 0.5, avoid: 1.0}}
      - selector:
          name: Act
          children:
            - behaviour: EpisodeEnd
            - subtree: intervene
            - behaviour: ExecuteVLA
              params: {vla: vla, n_action_steps: 8}
