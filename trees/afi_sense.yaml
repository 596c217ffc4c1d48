afi_tree: 1
name: afi_sense
description: >
  What AFI knows each tick before it acts: the EEF and its history, the task's stage, and the SAF rebuilt at
  2 Hz (and at once on a stage change) from the front RGB-D camera. Included by afi.yaml and the ablations.
plugins:
  robot: {kind: robot, type: sim_piper}
  perception: {kind: perception, type: sim_segmentation}
  decomposer: {kind: decomposer, type: rule_based}
  kinematics: {kind: kinematics, type: piper}
  target: {kind: subfield, type: target_guidance}
  obstacles: {kind: subfield, type: obstacle_avoidance}
  avoid: {kind: subfield, type: avoid_region}
tree:
  sequence:
    name: Sense
    children:
      - behaviour: ObserveState
      # A release more than 0.1 m from the place target is a drop (the policy lets go to grasp again):
      # the stage goes back to the pick, so the field and the trap monitor follow the object again.
      - behaviour: StageTracker
        params: {release_radius_m: 0.1}
      - behaviour: UpdateSAF
        params: {rate_hz: 2.0, resolution: 64, smoothing_sigma_vox: 2.0, subfields: {target: 1.0, obstacles: 0.5, avoid: 1.0}}
