"""The `afi_flow` VLA plugin: AfiFlow behind `afi_bt.interfaces.VLABackbone`, K chunks in one batched pass."""

from __future__ import annotations

import numpy as np
import torch

from afi_bt.plugins.vla.afi_flow.configuration_afi_flow import AfiFlowPolicyConfig, resolve_checkpoint
from afi_bt.plugins.vla.afi_flow.modeling_afi_flow import (
    AfiFlowModel,
    from_pretrained,
    instruction_token_ids,
    pack_token_ids,
)
from afi_bt.plugins.vla.demos import resize_rgb
from afi_bt.types import FloatArray, Observation


class AfiFlowPolicy:
    """The default VLA: samples K action chunks from a trained AfiFlow checkpoint.

    Args:
        config: plugin parameters; the checkpoint is loaded here (strictly: a mismatch raises CheckpointError).
        model: an already built model to wrap instead of loading `config.checkpoint_path` (tests, training).
    """

    def __init__(self, config: AfiFlowPolicyConfig | None = None, model: AfiFlowModel | None = None) -> None:
        self.config = config or AfiFlowPolicyConfig()
        if self.config.num_threads:
            torch.set_num_threads(self.config.num_threads)
        if model is None:
            model = from_pretrained(
                resolve_checkpoint(self.config.checkpoint_path), device=self.config.device
            )
        self.model = model.eval()
        self.model_config = model.config
        self.device = torch.device(self.config.device)
        self.chunk_length = self.model_config.chunk_length
        self.n_action_steps = min(
            self.config.n_action_steps or self.model_config.n_action_steps, self.chunk_length
        )
        self.num_inference_steps = self.config.num_inference_steps or self.model_config.num_inference_steps
        self._token_cache: dict[str, np.ndarray] = {}

    def reset(self) -> None:
        """Nothing is carried between queries (each chunk is sampled afresh), so there is nothing to forget."""

    def _observation_tensors(self, observation: Observation) -> tuple[torch.Tensor, torch.Tensor]:
        size = self.model_config.image_size_px
        images = []
        for name in self.model_config.camera_names:
            frame = observation.cameras.get(name)
            if frame is None:
                raise ValueError(
                    f"afi_flow needs camera '{name}' but the observation has {sorted(observation.cameras)}; "
                    "the checkpoint was trained on cameras " + ", ".join(self.model_config.camera_names)
                )
            images.append(resize_rgb(frame.rgb, size))
        stacked = np.stack(images)[None].transpose(0, 1, 4, 2, 3)
        image_t = torch.from_numpy(np.ascontiguousarray(stacked)).to(self.device, torch.float32) / 255.0
        state = np.concatenate([observation.joint_positions_rad, [observation.gripper_opening_m]]).astype(
            np.float32
        )
        return image_t, torch.from_numpy(state)[None].to(self.device)

    def sample_chunks(
        self, observation: Observation, num_samples: int, noise_std: float, rng: np.random.Generator
    ) -> FloatArray:
        """K chunks (K, H, 7) of absolute joint targets (rad) and gripper openings (m), in one batched pass.

        The initial flow noise is `noise_std * rng.standard_normal((K, H, 7))` in normalised action units, so
        the caller's generator alone decides the samples.
        """
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        if not np.isfinite(noise_std) or noise_std < 0:
            raise ValueError(f"noise_std must be finite and >= 0, got {noise_std}")
        cfg = self.model_config
        noise = rng.standard_normal((num_samples, cfg.chunk_length, cfg.action_dim)) * noise_std
        images, state = self._observation_tensors(observation)
        tokens = self._token_cache.get(observation.instruction)
        if tokens is None:
            tokens = instruction_token_ids(observation.instruction, cfg.text_hash_buckets)
            self._token_cache[observation.instruction] = tokens
        ids, offsets = pack_token_ids([tokens])
        with torch.inference_mode():
            cond = self.model.encode_observation(images, state, ids.to(self.device), offsets.to(self.device))
            noise_t = torch.from_numpy(noise).to(self.device, torch.float32)
            chunks = self.model.sample(cond.expand(num_samples, -1), noise_t, self.num_inference_steps)
        out = chunks.cpu().numpy().astype(np.float64)
        if cfg.relative_actions:
            out[:, :, :6] += np.asarray(observation.joint_positions_rad, dtype=np.float64)
        return out


def benchmark_sample_chunks(
    policy: AfiFlowPolicy, num_samples: int = 8, repeats: int = 50, image_hw: tuple[int, int] = (96, 128)
) -> dict[str, float]:
    """Median and 90th-percentile wall time of one `sample_chunks` call on a random observation, in ms."""
    import time

    from afi_bt.types import CameraFrame

    rng = np.random.default_rng(0)
    cameras = {
        name: CameraFrame(rng.integers(0, 255, (*image_hw, 3), dtype=np.uint8), None, np.eye(3), np.eye(4))
        for name in policy.model_config.camera_names
    }
    obs = Observation(0.0, np.array([0.0, 1.2, -1.2, 0.0, 0.9, 0.0]), 0.07, cameras, "Stack the brown tape.")
    times = []
    for i in range(repeats + 5):
        start = time.perf_counter()
        policy.sample_chunks(obs, num_samples, 1.5, rng)
        if i >= 5:
            times.append((time.perf_counter() - start) * 1e3)
    return {
        "num_samples": float(num_samples),
        "median_ms": float(np.median(times)),
        "p90_ms": float(np.percentile(times, 90)),
        "threads": float(torch.get_num_threads()),
    }


if __name__ == "__main__":
    import json
    import sys

    torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
    print(json.dumps(benchmark_sample_chunks(AfiFlowPolicy())))
