"""YAML tree definitions shipped with afi-bt (installed as `afi_bt.trees`); `afi run NAME` finds them here."""
