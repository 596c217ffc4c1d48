afi_tree: 1
name: afi_ensemble
description: >
  The paper's pi0 + pi0.5 row: two independently trained default policies; the first drives, ProbeVLA pools
  the chunks of both at every waypoint and the scorer picks among all of them.
include:
  sense: ../afi_sense.yaml
plugins:
  vla: {kind: vla, type: afi_flow}
  vla_b: {kind: vla, type: afi_flow, params: {checkpoint_path: afi_flow_seed1}}
episode: {robot: robot, max_steps: 300, task: place_carrot, condition: position}
# Parameters as in ../afi_intervention.yaml except the ablated part (a test in tests/test_treefile_build.py checks it).
tree:
  sequence:
    name: AFI ensemble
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
                  - behaviour: Rollback
                  - behaviour: SampleWaypoints
                    params: {count: 10, radius_m: 0.2, clearance_above_target_m: 0.05}
                  - behaviour: ProbeVLA
                    params: {vlas: [vla, vla_b], num_samples: 4, noise_std: 1.0, timeout_s: 2.5}
                  - behaviour: Score
                  - behaviour: Commit
                    params: {execute_steps: 8}
            - behaviour: ExecuteVLA
              params: {vla: vla, n_action_steps: 8}
