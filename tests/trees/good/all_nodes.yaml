afi_tree: 1
description: every composite and decorator, around test doubles
plugins:
  vla: {kind: vla, type: fake_vla, params: {noise_std: 0.5}}
  target: {kind: subfield, type: fake_target}
  robot: {kind: robot, type: fake_robot, params: {control_rate_hz: 20.0}}
episode:
  robot: robot
  max_steps: 50
  seed: 7
tree:
  parallel:
    name: Everything
    policy: success_on_selected
    selected: [Main]
    synchronise: true
    children:
      - sequence:
          name: Main
          memory: true
          children:
            - behaviour: UsePlugins
              params: {vla: vla, subfields: {target: 1.0}}
            - inverter:
                child: {behaviour: CountTicks, name: Fails, params: {status: failure}}
            - retry:
                num_failures: 3
                child: {behaviour: ReturnStatus, name: Flaky, params: {statuses: [failure, success]}}
            - repeat:
                num_success: 2
                child: {behaviour: CountTicks, name: Twice}
            - timeout:
                duration_s: 1.0
                child: {behaviour: CountTicks, name: Quick}
            - oneshot:
                policy: on_successful_completion
                child: {behaviour: CountTicks, name: Once}
            - rate_limit:
                rate_hz: 5.0
                child: {behaviour: CountTicks, name: Slow}
            - failure_is_success:
                child: {behaviour: CountTicks, name: F2S, params: {status: failure}}
            - running_is_success:
                child: {behaviour: CountTicks, name: R2S, params: {status: running}}
            - success_is_running:
                child: {behaviour: CountTicks, name: Background}
      - selector:
          name: Side
          children:
            - running_is_failure:
                child: {behaviour: CountTicks, name: R2F, params: {status: running}}
            - success_is_failure:
                child: {behaviour: CountTicks, name: S2F}
            - failure_is_running:
                child: {behaviour: CountTicks, name: F2R, params: {status: failure}}
      - parallel:
          name: Both
          policy: success_on_one
          children:
            - behaviour: CountTicks
              name: P1
            - behaviour: CountTicks
              name: P2
              params: {status: running}
