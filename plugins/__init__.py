"""Built-in plugins of afi-bt (installed as `afi_bt.plugins`): VLA backbones, subfields, perception, decomposers."""
