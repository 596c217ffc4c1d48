afi_tree: 1
description: a fragment meant for inclusion; it declares the plugins it uses, so it also validates alone
plugins:
  vla: {kind: vla, type: fake_vla}
  target: {kind: subfield, type: fake_target, params: {sigma_m: 0.1}}
tree:
  sequence:
    name: Intervene
    children:
      - behaviour: CountTicks
        name: Detect
      - behaviour: UsePlugins
        name: Probe
        params: {vla: vla, subfields: {target: 1.0}}
