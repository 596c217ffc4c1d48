afi_tree: 1
name: afi_no_rollback
description: "Ablation (paper Table 3): AFI without rollback; waypoints are sampled around where the trap was detected."
plugins:
  robot: {kind: robot, type: sim_piper}
  vla: {kind: vla, type: afi_flow}
  perception: {kind: perception, type: sim_segmentation}
  decomposer: {kind: decomposer, type: rule_based}
  kinematics: {kind: kinematics, type: piper}
  target: {kind: subfield, type: target_guidance}
  obstacles: {kind: subfield, type: obstacle_avoidance}
  avoid: {kind: subfield, type: avoid_region}
episode: {robot: robot, max_steps: 300, task: place_carrot, condition: position}
tree:
  sequence:
    name: AFI without rollback
    children:
      - behaviour: ObserveState
      - behaviour: StageTracker
      - behaviour: UpdateSAF
        params: {rate_hz: 2.0, resolution: 64, subfields: {target: 1.0, obstacles: 0.5, avoid: 1.0}}
      - selector:
          name: Act
          children:
            - behaviour: EpisodeEnd
            - sequence:
                name: Intervene
                memory: true
                children:
                  - behaviour: TrapMonitor
                  - behaviour: SampleWaypoints
                    remap: {centre_m: eef_position_m}
                  - behaviour: ProbeVLA
                  - behaviour: Score
                  - behaviour: Commit
                    params: {execute_steps: 16}
            - behaviour: ExecuteVLA
