"""Train AfiFlow on simulated expert demonstrations: `python -m afi_bt.plugins.vla.afi_flow.train_afi_flow`."""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from afi_bt.plugins.vla.afi_flow.configuration_afi_flow import AfiFlowConfig
from afi_bt.plugins.vla.afi_flow.modeling_afi_flow import (
    AfiFlowModel,
    augment_images,
    instruction_token_ids,
    pack_token_ids,
    save_pretrained,
)
from afi_bt.plugins.vla.demos import (
    TASKS,
    DemoDataset,
    DemoRecordingConfig,
    load_demonstrations,
    record_demonstrations,
)


@dataclass
class TrainConfig:
    """Optimisation settings.

    Attributes:
        steps: optimiser steps.
        batch_size: observations per step (each with `noise_samples_per_observation` flow draws).
        learning_rate: AdamW peak learning rate (linear warm-up, cosine decay to 10 %).
        weight_decay: AdamW weight decay.
        warmup_steps: steps of linear warm-up.
        ema_decay: decay of the exponential moving average of the weights that is saved (0 = save the raw ones).
        grad_clip_norm: gradient norm clip.
        seed: seeds torch and the data order.
        num_threads: torch intra-op threads.
    """

    steps: int = 20000
    batch_size: int = 64
    learning_rate: float = 3e-4
    weight_decay: float = 1e-4
    warmup_steps: int = 500
    ema_decay: float = 0.999
    grad_clip_norm: float = 1.0
    seed: int = 0
    num_threads: int = 2

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 1:
            raise ValueError("steps and batch_size must be >= 1")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.learning_rate <= 0:
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate}")


class BatchSampler:
    """Deterministic epochs of shuffled frames, turned into training tensors (images stay uint8 until used)."""

    def __init__(self, dataset: DemoDataset, model_config: AfiFlowConfig, batch_size: int, seed: int) -> None:
        self.dataset = dataset
        self.config = model_config
        self.batch_size = min(batch_size, len(dataset))
        self.rng = np.random.default_rng(seed)
        self.order: np.ndarray = np.empty(0, dtype=np.int64)
        self.position = 0
        tokens = [
            instruction_token_ids(text, model_config.text_hash_buckets) for text in dataset.instructions
        ]
        self.tokens_of_episode = tokens

    def next_batch(self) -> dict[str, torch.Tensor]:
        if self.position + self.batch_size > len(self.order):
            self.order = self.rng.permutation(len(self.dataset))
            self.position = 0
        frames = np.sort(self.order[self.position : self.position + self.batch_size])
        self.position += self.batch_size
        ds = self.dataset
        images = torch.from_numpy(ds.images[frames]).permute(0, 1, 4, 2, 3).float().div_(255.0)
        chunks = ds.action[ds.chunk_indices(frames, self.config.chunk_length)]
        if self.config.relative_actions:
            chunks = relative_chunks(chunks, ds.state[frames])
        ids, offsets = pack_token_ids([self.tokens_of_episode[e] for e in ds.episode_of_frame[frames]])
        return {
            "images": images,
            "state": torch.from_numpy(ds.state[frames]),
            "actions": torch.from_numpy(chunks),
            "token_ids": ids,
            "token_offsets": offsets,
        }


def relative_chunks(chunks: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(B, H, 7) chunks with their 6 joint targets made relative to each frame's observed joints (B, 7)."""
    out = chunks.copy()
    out[:, :, :6] -= state[:, None, :6]
    return out


def action_statistics(dataset: DemoDataset, model_config: AfiFlowConfig) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std (7,) of the targets the head learns: absolute actions, or whole relative chunks."""
    if not model_config.relative_actions:
        stats = dataset.statistics()
        return stats["action_mean"], stats["action_std"]
    frames = np.arange(len(dataset))
    chunks = dataset.action[dataset.chunk_indices(frames, model_config.chunk_length)]
    flat = relative_chunks(chunks, dataset.state).reshape(-1, chunks.shape[-1])
    return flat.mean(0), flat.std(0)


def _learning_rate(step: int, config: TrainConfig) -> float:
    if step < config.warmup_steps:
        return config.learning_rate * (step + 1) / config.warmup_steps
    progress = (step - config.warmup_steps) / max(1, config.steps - config.warmup_steps)
    return config.learning_rate * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0))))


def train(
    dataset: DemoDataset,
    model_config: AfiFlowConfig,
    train_config: TrainConfig,
    show_progress: bool = False,
) -> tuple[AfiFlowModel, list[float]]:
    """Fit AfiFlow to `dataset`; returns the (EMA) model and the loss of every step. Reproducible from the seed."""
    torch.set_num_threads(train_config.num_threads)
    torch.manual_seed(train_config.seed)
    generator = torch.Generator().manual_seed(train_config.seed)
    model = AfiFlowModel(model_config)
    stats = dataset.statistics()
    action_mean, action_std = action_statistics(dataset, model_config)
    model.set_normalization(stats["state_mean"], stats["state_std"], action_mean, action_std)
    ema = copy.deepcopy(model).eval() if train_config.ema_decay > 0 else None
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=train_config.learning_rate, weight_decay=train_config.weight_decay
    )
    sampler = BatchSampler(dataset, model_config, train_config.batch_size, train_config.seed)
    losses: list[float] = []
    steps: Any = range(train_config.steps)
    if show_progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc="train afi_flow", unit="step", file=sys.stderr)
    model.train()
    for step in steps:
        batch = sampler.next_batch()
        images = augment_images(
            batch["images"], model_config.augment_shift_px, model_config.augment_brightness, generator
        )
        loss = model.flow_matching_loss(
            images, batch["state"], batch["token_ids"], batch["token_offsets"], batch["actions"], generator
        )
        for group in optimizer.param_groups:
            group["lr"] = _learning_rate(step, train_config)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), train_config.grad_clip_norm)
        optimizer.step()
        if ema is not None:
            # Warm the average up quickly so that short runs do not save mostly-initial weights.
            decay = min(train_config.ema_decay, (1.0 + step) / (10.0 + step))
            with torch.no_grad():
                for p_ema, p in zip(ema.parameters(), model.parameters(), strict=True):
                    p_ema.lerp_(p, 1.0 - decay)
        losses.append(float(loss.detach()))
        if show_progress and step % 50 == 0:
            steps.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}")
    final = ema if ema is not None else model
    return final.eval(), losses


# DemoRecordingConfig fields set from the command line (`--reset-jitter-m` ...), with their help texts.
RECORDING_OPTIONS = {
    "reset_jitter_m": "object position jitter of the recorded scenes, m",
    "perturbation_rad": "DART-style joint-target noise while recording (the clean expert targets are the labels), rad",
    "start_pose_jitter_rad": "in perturbed demonstrations, start from a pose this far (per joint, uniform) from home, rad",
    "perturbed_fraction": "share of demonstrations that are perturbed (start pose and joint-target noise)",
    "local_fraction": "share of local-skill demonstrations: the pick area laid out elsewhere, the arm started near the object",
    "local_layout_shift_m": "radius of the layout shifts of local-skill demonstrations, m",
    "local_layout_min_shift_m": "inner radius of those shifts (a ring: none near the training layout), m",
    "local_start_xy_m": "how far sideways from the object a local-skill demonstration may start, m",
}


def make_recording_driver(reset_jitter_m: float) -> Any:
    """The simulated Piper as demonstrations are recorded: RGB only, the recording's reset jitter."""
    from afi_bt.registry import default_registry

    return default_registry().create(
        "robot",
        "sim_piper",
        {"front_depth": False, "front_segmentation": False, "reset_jitter_m": reset_jitter_m},
    )


def make_recording_expert() -> Any:
    from afi_bt.registry import default_registry

    return default_registry().create("vla", "sim_expert", {})


def _task_count(text: str) -> tuple[str, int]:
    task, _, count = text.partition("=")
    if task not in TASKS or not count.isdigit():
        raise argparse.ArgumentTypeError(f"expected TASK=N with TASK one of {', '.join(TASKS)}, got {text!r}")
    return task, int(count)


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="train_afi_flow",
        description="Record simulated expert demonstrations and train the AfiFlow policy.",
    )
    parser.add_argument("--out", required=True, type=Path, help="checkpoint directory to write")
    parser.add_argument(
        "--demos-dir", type=Path, default=None, help="demonstration cache (default: OUT/demos)"
    )
    parser.add_argument("--demos-per-task", type=int, default=60)
    parser.add_argument(
        "--task-demos",
        nargs="+",
        default=[],
        type=_task_count,
        metavar="TASK=N",
        help="per-task counts that replace --demos-per-task for the tasks named (e.g. slot_pen=240)",
    )
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--steps", type=int, default=TrainConfig.steps)
    parser.add_argument("--batch-size", type=int, default=TrainConfig.batch_size)
    parser.add_argument("--learning-rate", type=float, default=TrainConfig.learning_rate)
    parser.add_argument("--seed", type=int, default=0)
    for name, help_text in RECORDING_OPTIONS.items():
        parser.add_argument(
            "--" + name.replace("_", "-"),
            type=float,
            default=getattr(DemoRecordingConfig, name),
            help=help_text,
        )
    parser.add_argument("--threads", type=int, default=2, help="torch threads for training")
    parser.add_argument(
        "--record-workers", type=int, default=2, help="processes recording demonstrations (one task each)"
    )
    parser.add_argument("--chunk-length", type=int, default=AfiFlowConfig.chunk_length)
    parser.add_argument("--n-action-steps", type=int, default=AfiFlowConfig.n_action_steps)
    parser.add_argument("--image-size", type=int, default=AfiFlowConfig.image_size_px)
    parser.add_argument(
        "--relative-actions",
        action="store_true",
        help="predict joint targets relative to the observed joints (openpi's delta actions)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Record (or reuse) demonstrations, train, write OUT/config.json, OUT/model.safetensors, OUT/train_info.json."""
    args = _build_parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    demos_dir = args.demos_dir or args.out / "demos"
    model_config = AfiFlowConfig(
        chunk_length=args.chunk_length,
        n_action_steps=args.n_action_steps,
        image_size_px=args.image_size,
        relative_actions=args.relative_actions,
    )
    train_config = TrainConfig(
        steps=args.steps,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        seed=args.seed,
        num_threads=args.threads,
    )
    record_config = DemoRecordingConfig(
        tasks=tuple(args.tasks),
        demos_per_task=args.demos_per_task,
        task_demos=dict(args.task_demos),
        image_size_px=args.image_size,
        camera_names=model_config.camera_names,
        **{name: getattr(args, name) for name in RECORDING_OPTIONS},
    )
    started = time.perf_counter()
    show = not args.no_progress
    progress = None
    if show:
        from tqdm import tqdm

        bar = tqdm(
            total=sum(map(record_config.demos_for, record_config.tasks)),
            desc="record demos",
            unit="ep",
            file=sys.stderr,
        )

        def progress(kept: int, message: str) -> None:
            bar.n = kept
            bar.set_postfix_str(message[-60:])
            bar.refresh()

    record_demonstrations(
        demos_dir,
        record_config,
        partial(make_recording_driver, record_config.reset_jitter_m),
        make_recording_expert,
        progress=progress,
        workers=args.record_workers,
    )
    if show:
        bar.close()
    record_s = time.perf_counter() - started
    dataset = load_demonstrations(demos_dir, model_config.camera_names)
    dataset_tasks = set(dataset.tasks)
    subset = np.isin(np.asarray(dataset.tasks)[dataset.episode_of_frame], list(args.tasks))
    if not subset.all() or dataset_tasks - set(args.tasks):
        raise SystemExit("the demonstration cache holds other tasks than --tasks; use a separate --demos-dir")
    started = time.perf_counter()
    model, losses = train(dataset, model_config, train_config, show_progress=show)
    train_s = time.perf_counter() - started
    save_pretrained(model, args.out)
    info = {
        "command": "python -m afi_bt.plugins.vla.afi_flow.train_afi_flow "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "train_config": asdict(train_config),
        "episodes": len(dataset.episode_end),
        "frames": len(dataset),
        "tasks": sorted(dataset_tasks),
        "record_seconds": round(record_s, 1),
        "train_seconds": round(train_s, 1),
        "loss_first_100": float(np.mean(losses[:100])),
        "loss_last_100": float(np.mean(losses[-100:])),
        "torch": torch.__version__,
    }
    (args.out / "train_info.json").write_text(json.dumps(info, indent=2) + "\n")
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
