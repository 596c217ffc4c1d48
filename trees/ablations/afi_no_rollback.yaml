afi_tree: 1
name: afi_no_rollback
description: "Ablation (paper Table 3): AFI without rollback; waypoints are sampled around where the trap was detected."
include:
  sense: ../afi_sense.yaml
plugins:
  vla: {kind: vla, type: afi_flow}
episode: {robot: robot, max_steps: 300, task: place_carrot, condition: position}
# Parameters as in ../afi_intervention.yaml except the ablated part (a test in tests/test_treefile_build.py checks it).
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
                    params: {window_s: 1.5, eps_stuck_m: 0.03, eps_far_m: 0.15, eps_joint_rad: 0.15, max_interventions: 3}
                  - behaviour: SampleWaypoints
                    params: {count: 10, radius_m: 0.2, clearance_above_target_m: 0.05}
                    remap: {centre_m: eef_position_m}
                  - behaviour: ProbeVLA
                    params: {vlas: [vla], num_samples: 8, noise_std: 1.0, timeout_s: 2.5}
                  - behaviour: Score
                  - behaviour: Commit
                    params: {execute_steps: 8}
            - behaviour: ExecuteVLA
              params: {vla: vla, n_action_steps: 8}
