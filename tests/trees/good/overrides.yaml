afi_tree: 1
plugins:
  vla: {kind: vla, type: fake_vla, params: {noise_std: 1.0}}
  target: {kind: subfield, type: fake_target}
  obstacles: {kind: subfield, type: fake_obstacles}
episode:
  max_steps: 250
tree:
  sequence:
    name: Root
    children:
      - behaviour: UsePlugins
        name: SAF 2.0 Hz
        params: {vla: vla, subfields: {target: 1.0}}
      - retry:
          name: Retry Probe
          num_failures: 2
          child: {behaviour: CountTicks, name: Probe}
      - behaviour: Checked
        name: Checked
