"""Robot drivers of afi-bt (installed as `afi_bt.robots`): the simulated Piper (MuJoCo) and the real Piper (CAN)."""
