"""AfiFlow's configurations: the model's (saved as config.json beside the weights) and the VLA plugin's parameters."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from afi_bt.types import ACTION_DIM, NUM_ARM_JOINTS

#: The checkpoint shipped with the package (trained by `train_afi_flow`; see its README.md).
DEFAULT_CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints" / "afi_flow_default"


def resolve_checkpoint(path_or_name: str) -> Path:
    """A checkpoint directory: `path_or_name` itself, else the shipped checkpoint of that name, else the default."""
    if not path_or_name:
        return DEFAULT_CHECKPOINT_DIR
    path = Path(path_or_name).expanduser()
    shipped = DEFAULT_CHECKPOINT_DIR.parent / path_or_name
    return path if path.exists() or not shipped.exists() else shipped


#: The value of the `"type"` key in config.json (as LeRobot names its policies there).
POLICY_TYPE = "afi_flow"


@dataclass
class AfiFlowConfig:
    """Architecture and sampling settings of the AfiFlow policy.

    Attributes:
        chunk_length: H, the number of future actions one sample holds (at the driver's control rate).
        n_action_steps: how many of a chunk's steps a closed-loop caller executes before it re-queries.
        camera_names: the observation cameras the policy sees, in order; each gets its own encoder.
        image_size_px: images are resized (area interpolation) to this square side before encoding.
        state_dim: proprioception size: 6 joint angles (rad) and the gripper opening (m).
        action_dim: action size: 6 absolute joint targets (rad) and the gripper opening (m).
        conv_channels: output channels of the four stride-2 convolutions of each camera encoder.
        image_feature_dim: each camera's feature size after its encoder.
        state_feature_dim: the proprioception MLP's output size.
        text_feature_dim: the instruction embedding size.
        text_hash_buckets: buckets of the hashed bag of words (and word bigrams) that encodes the instruction.
        time_embed_dim: size of the sinusoidal embedding of the flow time t.
        hidden_dim: width of the action head's residual MLP.
        num_head_blocks: residual blocks in the action head.
        num_inference_steps: Euler steps that integrate the flow from noise (t=1) to actions (t=0).
        augment_shift_px: largest random image translation during training, in pixels of `image_size_px`.
        augment_brightness: largest relative brightness/contrast change during training.
        noise_samples_per_observation: flow (noise, t) draws per observation in one training batch.
        relative_actions: the head predicts the 6 joint targets relative to the observed joints (openpi's delta
            actions); the policy adds the observed joints back, so callers still get absolute targets. The
            gripper opening stays absolute.
    """

    chunk_length: int = 20
    n_action_steps: int = 8
    camera_names: tuple[str, ...] = ("front", "wrist")
    image_size_px: int = 64
    state_dim: int = NUM_ARM_JOINTS + 1
    action_dim: int = ACTION_DIM
    conv_channels: tuple[int, ...] = (16, 32, 64, 64)
    image_feature_dim: int = 128
    state_feature_dim: int = 64
    text_feature_dim: int = 64
    text_hash_buckets: int = 1024
    time_embed_dim: int = 64
    hidden_dim: int = 256
    num_head_blocks: int = 3
    num_inference_steps: int = 10
    augment_shift_px: int = 3
    augment_brightness: float = 0.1
    noise_samples_per_observation: int = 2
    relative_actions: bool = False
    type: str = field(default=POLICY_TYPE)

    def __post_init__(self) -> None:
        self.camera_names = tuple(self.camera_names)
        self.conv_channels = tuple(self.conv_channels)
        if self.type != POLICY_TYPE:
            raise ValueError(
                f"config type is '{self.type}', expected '{POLICY_TYPE}': this is not an AfiFlow config"
            )
        if self.chunk_length < 1:
            raise ValueError(f"chunk_length must be >= 1, got {self.chunk_length}")
        if not 1 <= self.n_action_steps <= self.chunk_length:
            raise ValueError(
                f"n_action_steps must be in 1..chunk_length ({self.chunk_length}), got {self.n_action_steps}"
            )
        if not self.camera_names:
            raise ValueError("camera_names must name at least one camera, e.g. ('front', 'wrist')")
        if len(self.conv_channels) != 4:
            raise ValueError(
                f"conv_channels must hold 4 channel counts (4 stride-2 layers), got {self.conv_channels}"
            )
        # Four stride-2 layers leave (S/16)^2 cells; a single cell would make GroupNorm degenerate at batch 1.
        if self.image_size_px < 32 or self.image_size_px % 16:
            raise ValueError(f"image_size_px must be a multiple of 16 and >= 32, got {self.image_size_px}")
        if self.action_dim != ACTION_DIM:
            raise ValueError(f"action_dim must be {ACTION_DIM} (6 joints + gripper), got {self.action_dim}")
        if self.num_inference_steps < 1:
            raise ValueError(f"num_inference_steps must be >= 1, got {self.num_inference_steps}")
        for name in (
            "image_feature_dim",
            "state_feature_dim",
            "text_feature_dim",
            "text_hash_buckets",
            "hidden_dim",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.time_embed_dim < 2 or self.time_embed_dim % 2:
            raise ValueError(f"time_embed_dim must be even and >= 2, got {self.time_embed_dim}")
        if self.augment_shift_px < 0 or not 0.0 <= self.augment_brightness < 1.0:
            raise ValueError("augment_shift_px must be >= 0 and augment_brightness in [0, 1)")
        if self.noise_samples_per_observation < 1:
            raise ValueError(
                f"noise_samples_per_observation must be >= 1, got {self.noise_samples_per_observation}"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> AfiFlowConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown AfiFlow config keys {unknown}; known: {sorted(known)}")
        return cls(**values)

    @classmethod
    def load(cls, path: str | Path) -> AfiFlowConfig:
        try:
            values = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"cannot read AfiFlow config {path}: {exc}") from exc
        if not isinstance(values, dict):
            raise ValueError(f"{path}: expected a JSON object, got {type(values).__name__}")
        return cls.from_dict(values)


@dataclass
class AfiFlowPolicyConfig:
    """Parameters of the `afi_flow` VLA plugin.

    Attributes:
        checkpoint_path: directory with config.json and model.safetensors, or the name of a checkpoint shipped
            in plugins/vla/checkpoints ("afi_flow_default", "afi_flow_seed1"); empty = the shipped default.
        device: torch device to run on ("cpu", "cuda", "cuda:1").
        num_inference_steps: Euler steps from noise to actions; 0 = the checkpoint's own (10).
        n_action_steps: steps of each chunk a closed-loop caller should execute before re-querying; 0 = the
            checkpoint's own.
        num_threads: torch intra-op threads (process-wide); 0 = leave torch's setting alone. One thread is
            the default because this model is small: one K=8 query took 22 ms with 1 thread and 950 ms with 2
            on the shared 2-core machine (OpenMP threads spin when another process holds a core).
    """

    checkpoint_path: str = ""
    device: str = "cpu"
    num_inference_steps: int = 0
    n_action_steps: int = 0
    num_threads: int = 1

    def __post_init__(self) -> None:
        if self.num_inference_steps < 0:
            raise ValueError(
                f"num_inference_steps must be >= 0 (0 = checkpoint's), got {self.num_inference_steps}"
            )
        if self.n_action_steps < 0:
            raise ValueError(f"n_action_steps must be >= 0 (0 = checkpoint's), got {self.n_action_steps}")
        if self.num_threads < 0:
            raise ValueError(f"num_threads must be >= 0 (0 = torch's default), got {self.num_threads}")
        if not (self.device == "cpu" or self.device.startswith(("cuda", "mps"))):
            raise ValueError(f"device must be 'cpu', 'cuda[:N]' or 'mps', got '{self.device}'")
