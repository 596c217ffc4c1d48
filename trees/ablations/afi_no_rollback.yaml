afi_tree: 1
name: afi_no_rollback
description: "Ablation (paper Table 3): AFI without rollback; waypoints are sampled around where the trap was detected."
include:
  sense: ../afi_sense.yaml
plugins:
  vla: {kind: vla, type: afi_flow}
episode: {robot: robot, max_steps: 300, task: place_carrot, condition: position}
tree:
  sequence:
    name: AFI without rollback
    children:
      - subtree: sense
      - selector:
          name: Act
          children:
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
              params: {vla: vla, n_action_steps: 8}
