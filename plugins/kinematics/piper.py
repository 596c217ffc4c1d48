"""The Piper's kinematics as a plugin ("piper"): its parameters and the factory the registry calls."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from afi_bt.kinematics.piper_kinematics import PiperKinematics


@dataclass
class PiperKinematicsConfig:
    """Parameters of the AgileX Piper's forward and inverse kinematics.

    Attributes:
        backend: forward kinematics through the closed-form modified-DH chain in numpy ("numpy", fast enough
            for the scorer's 4,000 configurations in a fraction of a millisecond) or pytorch-kinematics on
            the shipped URDF ("torch", several milliseconds on a CPU).
        dtype: floating-point type of the forward kinematics, "float64" or "float32"; IK always uses float64.
        ik_tolerance_m: IK reports a target as reached when the tool-centre point lands this close to it.
        ik_axis_tolerance_rad: when a caller asks for a tool-axis direction, the axis must also be within
            this angle for the target to count as reached.
        ik_axis_weight_m: how many metres of position error one radian of tool-axis error is worth to the
            solver (larger: the axis wins over the position when both cannot be met).
        ik_max_iterations: damped-least-squares iterations per start.
        ik_restarts: extra starts for a target the seed alone did not reach (half near the seed, half
            uniform within the joint limits); 0 disables them.
        ik_restart_spread_rad: standard deviation of the near-seed restarts' perturbation.
        seed: seed of the restarts' random generator (each call restarts it, so IK is reproducible).
    """

    backend: Literal["numpy", "torch"] = "numpy"
    dtype: Literal["float64", "float32"] = "float64"
    ik_tolerance_m: float = 0.005
    ik_axis_tolerance_rad: float = 0.1
    ik_axis_weight_m: float = 0.1
    ik_max_iterations: int = 100
    ik_restarts: int = 8
    ik_restart_spread_rad: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if self.backend not in ("numpy", "torch"):
            raise ValueError(f"backend must be 'numpy' or 'torch', got {self.backend!r}")
        if self.dtype not in ("float64", "float32"):
            raise ValueError(f"dtype must be 'float64' or 'float32', got {self.dtype!r}")
        if not 0.0 < self.ik_tolerance_m <= 0.1:
            raise ValueError(
                f"ik_tolerance_m must be in (0, 0.1] m, got {self.ik_tolerance_m}; 0.005 (5 mm) suits grasping"
            )
        if not 0.0 < self.ik_axis_tolerance_rad <= 3.1416:
            raise ValueError(f"ik_axis_tolerance_rad must be in (0, pi], got {self.ik_axis_tolerance_rad}")
        if self.ik_axis_weight_m <= 0.0:
            raise ValueError(f"ik_axis_weight_m must be positive, got {self.ik_axis_weight_m}; try 0.1")
        if self.ik_max_iterations < 1:
            raise ValueError(f"ik_max_iterations must be at least 1, got {self.ik_max_iterations}")
        if self.ik_restarts < 0:
            raise ValueError(f"ik_restarts must be 0 or more, got {self.ik_restarts}")
        if self.ik_restart_spread_rad <= 0.0:
            raise ValueError(f"ik_restart_spread_rad must be positive, got {self.ik_restart_spread_rad}")


def build_piper_kinematics(config: PiperKinematicsConfig) -> PiperKinematics:
    """The registry's factory: a `PiperKinematics` with the config's settings."""
    return PiperKinematics(**dataclasses.asdict(config))
