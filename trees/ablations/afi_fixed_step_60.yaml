afi_tree: 1
name: afi_fixed_step_60
description: "Ablation (paper Table 3): intervene once at step 60 instead of detecting a memory trap."
include:
  sense: ../afi_sense.yaml
plugins:
  vla: {kind: vla, type: afi_flow}
episode: {robot: robot, max_steps: 300, task: place_carrot, condition: position}
# Parameters as in ../afi_intervention.yaml except the ablated part (a test in tests/test_treefile_build.py checks it).
tree:
  sequence:
    name: AFI fixed step 60
    children:
      - subtree: sense
      - selector:
          name: Act
          children:
            - sequence:
                name: Intervene
                memory: true
                children:
                  - behaviour: FixedStepTrigger
                    params: {at_step: 60}
                  - behaviour: Rollback
                  - behaviour: SampleWaypoints
                    params: {count: 10, radius_m: 0.2, clearance_above_target_m: 0.05}
                  - behaviour: ProbeVLA
                    params: {vlas: [vla], num_samples: 8, noise_std: 1.0, timeout_s: 2.5}
                  - behaviour: Score
                  - behaviour: Commit
                    params: {execute_steps: 8}
            - behaviour: ExecuteVLA
              params: {vla: vla, n_action_steps: 8}
