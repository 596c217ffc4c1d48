"""Parameters of the simulated Piper driver (cameras, rates, physics, reset jitter)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class SimPiperConfig:
    """How the simulated Piper runs.

    Attributes:
        image_width: front camera image width in pixels.
        image_height: front camera image height in pixels.
        wrist_image_width: wrist camera image width in pixels.
        wrist_image_height: wrist camera image height in pixels.
        render_front: render the front RGB-D camera in every observation.
        render_wrist: render the wrist camera in every observation.
        front_depth: render the front camera's metric depth.
        front_segmentation: render the front camera's per-pixel object ids.
        wrist_depth: render the wrist camera's metric depth too.
        wrist_segmentation: render the wrist camera's per-pixel object ids too.
        front_fovy_deg: front camera vertical field of view (a D435's depth stream: about 58 deg).
        wrist_fovy_deg: wrist camera vertical field of view.
        shadows: render shadows (slower; off by default).
        control_rate_hz: control ticks per second; each tick steps the physics 1 / control_rate_hz seconds.
        physics_timestep_s: MuJoCo time step.
        max_joint_step_rad: largest joint motion per tick the safety filter allows.
        settle_s: simulated seconds the objects settle for at reset, and the success check's settling window.
        reset_jitter_m: the seed's jitter of object positions at reset (real resets vary by about 1 cm).
        reset_yaw_jitter_rad: the seed's jitter of object yaws at reset.
    """

    image_width: int = 128
    image_height: int = 96
    wrist_image_width: int = 128
    wrist_image_height: int = 96
    render_front: bool = True
    render_wrist: bool = True
    front_depth: bool = True
    front_segmentation: bool = True
    wrist_depth: bool = False
    wrist_segmentation: bool = False
    front_fovy_deg: float = 58.0
    wrist_fovy_deg: float = 70.0
    shadows: bool = False
    control_rate_hz: float = 10.0
    physics_timestep_s: float = 0.002
    max_joint_step_rad: float = 0.25
    settle_s: float = 0.3
    reset_jitter_m: float = 0.01
    reset_yaw_jitter_rad: float = 0.15

    def __post_init__(self) -> None:
        for name in ("image_width", "image_height", "wrist_image_width", "wrist_image_height"):
            value = getattr(self, name)
            if not 8 <= value <= 2048:
                raise ValueError(f"{name} must be between 8 and 2048 pixels, got {value}")
        for name in ("front_fovy_deg", "wrist_fovy_deg"):
            value = getattr(self, name)
            if not 10.0 <= value <= 150.0:
                raise ValueError(f"{name} must be between 10 and 150 degrees, got {value}")
        if not 0.5 <= self.control_rate_hz <= 100.0:
            raise ValueError(f"control_rate_hz must be between 0.5 and 100 Hz, got {self.control_rate_hz}")
        if not 1e-4 <= self.physics_timestep_s <= 0.01:
            raise ValueError(
                f"physics_timestep_s must be between 0.0001 and 0.01 s (stiff servos and grasps need small steps), "
                f"got {self.physics_timestep_s}"
            )
        substeps = 1.0 / (self.control_rate_hz * self.physics_timestep_s)
        if substeps < 1.0 or abs(substeps - round(substeps)) > 1e-6:
            raise ValueError(
                f"1 / control_rate_hz ({1.0 / self.control_rate_hz:g} s) must be a whole number of physics steps "
                f"of physics_timestep_s ({self.physics_timestep_s:g} s); for example 10 Hz with 0.002 s"
            )
        if not 0.0 < self.max_joint_step_rad <= 1.0:
            raise ValueError(
                f"max_joint_step_rad must be in (0, 1] rad per tick, got {self.max_joint_step_rad}"
            )
        if self.settle_s < 0.0:
            raise ValueError(f"settle_s must be >= 0 s, got {self.settle_s}")
        if not 0.0 <= self.reset_jitter_m <= 0.05:
            raise ValueError(f"reset_jitter_m must be between 0 and 0.05 m, got {self.reset_jitter_m}")
        if not 0.0 <= self.reset_yaw_jitter_rad <= 0.8:
            raise ValueError(
                f"reset_yaw_jitter_rad must be between 0 and 0.8 rad, got {self.reset_yaw_jitter_rad}"
            )

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(1.0 / (self.control_rate_hz * self.physics_timestep_s))
