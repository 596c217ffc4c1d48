"""AfiFlow's torch model: camera encoders, proprioception and instruction encoders, a flow-matching action head.

Flow matching follows pi0's convention: x_t = t * noise + (1 - t) * actions, the network regresses the velocity
u = noise - actions, and sampling integrates from t = 1 (noise) to t = 0 (actions) with Euler steps. States and
actions are normalised with the dataset's mean and std, which live in the checkpoint as buffers.
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import Tensor, nn
from torch.nn import functional as F

from afi_bt.plugins.vla.afi_flow.configuration_afi_flow import AfiFlowConfig

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
_WORD = re.compile(r"[a-z0-9]+")


class CheckpointError(ValueError):
    """A checkpoint directory is missing, unreadable, or its weights do not fit the model its config describes."""


def instruction_token_ids(instruction: str, num_buckets: int) -> np.ndarray:
    """Hash an instruction's lower-cased words and word bigrams into `num_buckets` ids (no vocabulary, no download).

    CRC32 keeps the hash identical across processes and Python versions (Python's `hash` is salted).
    """
    words = _WORD.findall(instruction.lower())
    grams = words + [f"{a} {b}" for a, b in zip(words, words[1:], strict=False)]
    if not grams:
        grams = ["<empty>"]
    return np.array([zlib.crc32(g.encode()) % num_buckets for g in grams], dtype=np.int64)


def pack_token_ids(token_lists: Sequence[np.ndarray]) -> tuple[Tensor, Tensor]:
    """Flatten per-sample token ids into (ids, offsets) for `nn.EmbeddingBag`."""
    lengths = [len(t) for t in token_lists]
    offsets = torch.tensor([0, *np.cumsum(lengths)[:-1].tolist()], dtype=torch.long)
    ids = torch.from_numpy(np.concatenate(token_lists)).long()
    return ids, offsets


def sinusoidal_embedding(t: Tensor, dim: int) -> Tensor:
    """(B,) times in [0, 1] -> (B, dim) sin/cos features at geometrically spaced frequencies."""
    half = dim // 2
    freqs = torch.exp(
        -math.log(1000.0) * torch.arange(half, dtype=t.dtype, device=t.device) / max(half - 1, 1)
    )
    angles = 2.0 * math.pi * t[:, None] * freqs[None, :] * 8.0
    return torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)


class CameraEncoder(nn.Module):
    """Four stride-2 convolutions (GroupNorm, SiLU), flattened into one feature vector per image."""

    def __init__(self, channels: Sequence[int], image_size_px: int, feature_dim: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        in_ch = 3
        for i, out_ch in enumerate(channels):
            kernel = 5 if i == 0 else 3
            layers += [
                nn.Conv2d(in_ch, out_ch, kernel, stride=2, padding=kernel // 2),
                nn.GroupNorm(min(8, out_ch), out_ch),
                nn.SiLU(),
            ]
            in_ch = out_ch
        self.conv = nn.Sequential(*layers)
        side = image_size_px // 16
        self.proj = nn.Sequential(
            nn.Flatten(), nn.Linear(in_ch * side * side, feature_dim), nn.LayerNorm(feature_dim)
        )

    def forward(self, images: Tensor) -> Tensor:
        """(B, 3, S, S) float images in [0, 1] -> (B, feature_dim)."""
        return self.proj(self.conv(images - 0.5))


class AdaLNBlock(nn.Module):
    """Residual MLP block whose LayerNorm is scaled and shifted by the conditioning (as DiT's adaLN)."""

    def __init__(self, hidden_dim: int, cond_dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(hidden_dim, elementwise_affine=False)
        self.modulation = nn.Linear(cond_dim, 3 * hidden_dim)
        self.mlp = nn.Sequential(
            nn.Linear(hidden_dim, hidden_dim * 2), nn.SiLU(), nn.Linear(hidden_dim * 2, hidden_dim)
        )
        # Zero-initialised gates make every block start as the identity, which keeps early training stable.
        nn.init.zeros_(self.modulation.weight)
        nn.init.zeros_(self.modulation.bias)

    def forward(self, h: Tensor, cond: Tensor) -> Tensor:
        scale, shift, gate = self.modulation(cond).chunk(3, dim=-1)
        return h + gate * self.mlp(self.norm(h) * (1.0 + scale) + shift)


class AfiFlowModel(nn.Module):
    """Images + proprioception + instruction -> velocity field over normalised action chunks.

    Args:
        config: the architecture (see `AfiFlowConfig`).
    """

    state_mean: Tensor
    state_std: Tensor
    action_mean: Tensor
    action_std: Tensor

    def __init__(self, config: AfiFlowConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        self.camera_encoders = nn.ModuleList(
            CameraEncoder(c.conv_channels, c.image_size_px, c.image_feature_dim) for _ in c.camera_names
        )
        self.state_encoder = nn.Sequential(
            nn.Linear(c.state_dim, c.state_feature_dim),
            nn.SiLU(),
            nn.Linear(c.state_feature_dim, c.state_feature_dim),
        )
        self.text_encoder = nn.EmbeddingBag(c.text_hash_buckets, c.text_feature_dim, mode="mean")
        obs_dim = len(c.camera_names) * c.image_feature_dim + c.state_feature_dim + c.text_feature_dim
        self.obs_proj = nn.Sequential(
            nn.Linear(obs_dim, c.hidden_dim), nn.SiLU(), nn.Linear(c.hidden_dim, c.hidden_dim)
        )
        self.time_proj = nn.Sequential(nn.Linear(c.time_embed_dim, c.hidden_dim), nn.SiLU())
        flat = c.chunk_length * c.action_dim
        self.action_in = nn.Linear(flat, c.hidden_dim)
        self.blocks = nn.ModuleList(AdaLNBlock(c.hidden_dim, c.hidden_dim) for _ in range(c.num_head_blocks))
        self.out_norm = nn.LayerNorm(c.hidden_dim)
        self.action_out = nn.Linear(c.hidden_dim, flat)
        self.register_buffer("state_mean", torch.zeros(c.state_dim))
        self.register_buffer("state_std", torch.ones(c.state_dim))
        self.register_buffer("action_mean", torch.zeros(c.action_dim))
        self.register_buffer("action_std", torch.ones(c.action_dim))

    # -- normalisation ---------------------------------------------------------------------------------------

    def set_normalization(
        self, state_mean: np.ndarray, state_std: np.ndarray, action_mean: np.ndarray, action_std: np.ndarray
    ) -> None:
        """Store the dataset statistics; stds are floored so that a constant dimension does not blow up."""
        for name, value in (
            ("state_mean", state_mean),
            ("state_std", np.maximum(state_std, 1e-3)),
            ("action_mean", action_mean),
            ("action_std", np.maximum(action_std, 1e-3)),
        ):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(value, dtype=np.float32)))

    def normalize_actions(self, actions: Tensor) -> Tensor:
        return (actions - self.action_mean) / self.action_std

    def unnormalize_actions(self, actions: Tensor) -> Tensor:
        return actions * self.action_std + self.action_mean

    # -- forward pieces --------------------------------------------------------------------------------------

    def encode_observation(
        self, images: Tensor, state: Tensor, token_ids: Tensor, token_offsets: Tensor
    ) -> Tensor:
        """Observation -> conditioning vector.

        Args:
            images: (B, C, 3, S, S) float in [0, 1], cameras in `config.camera_names` order.
            state: (B, state_dim) raw joints (rad) and gripper opening (m).
            token_ids, token_offsets: the instructions, packed by `pack_token_ids`.

        Returns:
            (B, hidden_dim) conditioning.
        """
        feats = [enc(images[:, i]) for i, enc in enumerate(self.camera_encoders)]
        feats.append(self.state_encoder((state - self.state_mean) / self.state_std))
        feats.append(self.text_encoder(token_ids, token_offsets))
        return self.obs_proj(torch.cat(feats, dim=-1))

    def velocity(self, x_t: Tensor, t: Tensor, obs_cond: Tensor) -> Tensor:
        """Predicted flow velocity (B, H, A) at normalised noisy chunks `x_t` (B, H, A) and times `t` (B,)."""
        cond = F.silu(obs_cond + self.time_proj(sinusoidal_embedding(t, self.config.time_embed_dim)))
        h = self.action_in(x_t.flatten(1))
        for block in self.blocks:
            h = block(h, cond)
        return self.action_out(self.out_norm(h)).view_as(x_t)

    def flow_matching_loss(
        self,
        images: Tensor,
        state: Tensor,
        token_ids: Tensor,
        token_offsets: Tensor,
        actions: Tensor,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Mean squared velocity error over `config.noise_samples_per_observation` (noise, t) draws per sample.

        Args:
            actions: (B, H, A) raw target chunks (rad, m).
            generator: the source of noise and times, for reproducible training.
        """
        reps = self.config.noise_samples_per_observation
        obs_cond = self.encode_observation(images, state, token_ids, token_offsets).repeat_interleave(
            reps, dim=0
        )
        target = self.normalize_actions(actions).repeat_interleave(reps, dim=0)
        noise = torch.randn(target.shape, generator=generator, dtype=target.dtype)
        # pi0 draws t from Beta(1.5, 1): more weight near the noisy end, where the chunk's mode is decided.
        u = torch.rand(target.shape[0], generator=generator, dtype=target.dtype)
        t = 0.001 + 0.999 * u.pow(1.0 / 1.5)
        x_t = t[:, None, None] * noise + (1.0 - t[:, None, None]) * target
        return F.mse_loss(self.velocity(x_t, t, obs_cond), noise - target)

    @torch.no_grad()
    def sample(self, obs_cond: Tensor, noise: Tensor, num_steps: int | None = None) -> Tensor:
        """Integrate the flow from `noise` (B, H, A) (normalised units) to raw action chunks (B, H, A)."""
        steps = num_steps or self.config.num_inference_steps
        dt = -1.0 / steps
        x = noise
        for i in range(steps):
            t = torch.full((x.shape[0],), 1.0 + i * dt, dtype=x.dtype, device=x.device)
            x = x + dt * self.velocity(x, t, obs_cond)
        return self.unnormalize_actions(x)


def augment_images(images: Tensor, shift_px: int, brightness: float, generator: torch.Generator) -> Tensor:
    """Random per-image translation (replicate padding) and brightness/contrast jitter, as VLA fine-tuning uses.

    Args:
        images: (B, C, 3, S, S) float in [0, 1].
    """
    b, c, ch, s, _ = images.shape
    flat = images.reshape(b * c, ch, s, s)
    if shift_px > 0:
        padded = F.pad(flat, (shift_px,) * 4, mode="replicate")
        offsets = torch.randint(0, 2 * shift_px + 1, (b * c, 2), generator=generator)
        rows = offsets[:, 0, None] + torch.arange(s)[None, :]
        cols = offsets[:, 1, None] + torch.arange(s)[None, :]
        idx = torch.arange(b * c)[:, None, None]
        flat = padded.permute(0, 2, 3, 1)[idx, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)
    if brightness > 0:
        gain = 1.0 + brightness * (2.0 * torch.rand(b * c, 1, 1, 1, generator=generator) - 1.0)
        bias = brightness * (2.0 * torch.rand(b * c, 1, 1, 1, generator=generator) - 1.0) * 0.5
        mean = flat.mean(dim=(1, 2, 3), keepdim=True)
        flat = ((flat - mean) * gain + mean + bias).clamp(0.0, 1.0)
    return flat.reshape(b, c, ch, s, s)


# Kept in float32 whatever the storage dtype: the normalisation statistics (joint means need the precision).
_FULL_PRECISION = ("state_mean", "state_std", "action_mean", "action_std")


def save_pretrained(
    model: AfiFlowModel, directory: str | Path, storage_dtype: torch.dtype = torch.float16
) -> Path:
    """Write `config.json` and `model.safetensors` (no pickle) into `directory`; returns the directory.

    Weights are stored as `storage_dtype` (float16 halves the shipped file; `from_pretrained` loads them back into
    the float32 model), the normalisation statistics always as float32.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    model.config.save(out / CONFIG_NAME)
    tensors = {
        k: v.detach().cpu().to(torch.float32 if k in _FULL_PRECISION else storage_dtype).contiguous()
        if v.is_floating_point()
        else v.detach().cpu().contiguous()
        for k, v in model.state_dict().items()
    }
    save_file(tensors, str(out / WEIGHTS_NAME), metadata={"format": "pt", "type": model.config.type})
    return out


def from_pretrained(directory: str | Path, device: str = "cpu") -> AfiFlowModel:
    """Build the model that `directory/config.json` describes and load `directory/model.safetensors` strictly.

    Raises:
        CheckpointError: a file is missing or unreadable, or any tensor is missing, unexpected or of another
            shape (unlike pi0's loader, a mismatch never falls back to random weights).
    """
    root = Path(directory)
    config_path, weights_path = root / CONFIG_NAME, root / WEIGHTS_NAME
    for path in (config_path, weights_path):
        if not path.is_file():
            raise CheckpointError(
                f"{path} does not exist; an AfiFlow checkpoint directory holds {CONFIG_NAME} and {WEIGHTS_NAME} "
                f"(train one with `python -m afi_bt.plugins.vla.afi_flow.train_afi_flow --out DIR`)"
            )
    try:
        config = AfiFlowConfig.load(config_path)
    except ValueError as exc:
        raise CheckpointError(f"{config_path}: {exc}") from exc
    try:
        tensors = load_file(str(weights_path))
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(f"cannot read {weights_path}: {exc}") from exc
    model = AfiFlowModel(config)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    wrong_shape = [
        f"{k}: checkpoint {tuple(tensors[k].shape)} vs model {tuple(v.shape)}"
        for k, v in expected.items()
        if k in tensors and tensors[k].shape != v.shape
    ]
    if missing or unexpected or wrong_shape:
        problems = []
        if missing:
            problems.append(f"missing {len(missing)} tensors (first: {', '.join(missing[:3])})")
        if unexpected:
            problems.append(f"{len(unexpected)} unexpected tensors (first: {', '.join(unexpected[:3])})")
        if wrong_shape:
            problems.append(f"{len(wrong_shape)} of another shape (first: {'; '.join(wrong_shape[:3])})")
        raise CheckpointError(
            f"{weights_path} does not match the model {config_path} describes: {'; '.join(problems)}. "
            "Were config.json and model.safetensors written by the same training run?"
        )
    # load_state_dict copies into the float32 parameters, so float16 storage comes back as float32.
    model.load_state_dict(tensors, strict=True)
    return model.to(device).eval()
