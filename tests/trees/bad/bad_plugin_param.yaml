afi_tree: 1
plugins:
  vla:
    kind: vla
    type: fake_vla
    params:
      noise_sdt: 1.5
  vla2:
    kind: vla
    type: fake_vla
    params:
      noise_std: -1.0
tree:
  behaviour: CountTicks
