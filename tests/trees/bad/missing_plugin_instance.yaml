afi_tree: 1
plugins:
  vla_main: {kind: vla, type: fake_vla}
  target: {kind: subfield, type: fake_target}
tree:
  behaviour: UsePlugins
  params:
    vla: vla_mian
    subfields: {target: 1.0, obstacle: 0.5}
