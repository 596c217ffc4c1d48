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
                  - behaviour: Rollback
                  - behaviour: SampleWaypoints
                  - behaviour: ProbeVLA
                    params: {vlas: [vla, vla_b], num_samples: 4}
                  - behaviour: Score
                  - behaviour: Commit
                    params: {execute_steps: 16}
            - behaviour: ExecuteVLA
              params: {vla: vla, n_action_steps: 8}
