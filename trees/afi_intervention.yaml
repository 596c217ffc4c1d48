afi_tree: 1
name: afi_intervention
description: >
  The intervention branch of AFI (paper Sec. 4): detect a memory trap, roll back to the lowest-cost recent
  position, sample low-cost waypoints, probe the VLA at each, score its chunks by cumulative SAF cost, commit.
plugins:
  vla: {kind: vla, type: afi_flow}
  kinematics: {kind: kinematics, type: piper}
tree:
  sequence:
    name: Intervene
    memory: true
    children:
      # eps_far must exceed how far a grasp point can lie from the target's centroid (the pen is grasped near
      # its end, 0.11 m from its centroid): at 0.08 m the stillness of that grasp was taken for a trap.
      # eps_joint: the expert turns the pen upright by up to 1.5 rad of wrist in 1.5 s while its TCP moves < 0.03 m;
      # the position-only criterion took that for a trap, so the joints must be still too.
      - behaviour: TrapMonitor
        params: {window_s: 1.5, eps_stuck_m: 0.03, eps_far_m: 0.15, eps_joint_rad: 0.15, max_interventions: 3}
      - behaviour: Rollback
      # The rollback point lies on the memorised path, up to 0.2 m from an object shifted 15 cm; with r = 0.15 the
      # waypoints stayed 7-10 cm short of the carrot (dev seeds 110-129: 3/20 at 0.15 m, 10/20 at 0.2 m).
      # clearance: the lowest-cost points lie on the object itself; waypoints there left the open fingers
      # resting on the lid's handle, and each move to the next waypoint stalled until its timeout. Dev seeds
      # 100-129, position, all four tasks: 80/120 at 0.03 m, 84/120 at 0.05 m (the lid 16/30 and 22/30).
      - behaviour: SampleWaypoints
        params: {count: 10, radius_m: 0.2, clearance_above_target_m: 0.05}
      - behaviour: ProbeVLA
        # The paper probes pi0 at noise 1.5; the small default policy then proposes out-of-limit wrist targets
        # in 59% of its chunks even in distribution (measured), so it is probed at its training noise.
        # A free move between waypoints takes under 1 s; a blocked one is given up after 2.5 s, not 6.
        params: {vlas: [vla], num_samples: 8, noise_std: 1.0, timeout_s: 2.5}
      - behaviour: Score
      # The winner runs for 8 steps, as many as ExecuteVLA runs of the policy's own chunks before it replans;
      # longer open-loop runs closed the gripper above the lid (dev seeds 100-129, position, carrot + lid:
      # 8 steps 39/60, 12 steps 30/60, 16 steps 29/60, 20 steps 29/60).
      - behaviour: Commit
        params: {execute_steps: 8}
