"""Tests of the AfiFlow policy: training, sampling, checkpoints, the plugin and the demonstration format."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from afi_bt.interfaces import VLABackbone
from afi_bt.plugins.vla.afi_flow.configuration_afi_flow import (
    DEFAULT_CHECKPOINT_DIR,
    AfiFlowConfig,
    AfiFlowPolicyConfig,
)
from afi_bt.plugins.vla.afi_flow.modeling_afi_flow import (
    AfiFlowModel,
    CheckpointError,
    from_pretrained,
    instruction_token_ids,
    save_pretrained,
)
from afi_bt.plugins.vla.afi_flow.policy_afi_flow import AfiFlowPolicy
from afi_bt.plugins.vla.afi_flow.train_afi_flow import TrainConfig, train
from afi_bt.plugins.vla.demos import (
    FORMAT,
    DemoDataset,
    EpisodeRecord,
    load_demonstrations,
    save_episode,
)
from afi_bt.types import CameraFrame, Observation

TINY = dict(
    chunk_length=6,
    n_action_steps=3,
    image_size_px=32,
    conv_channels=(4, 8, 8, 8),
    image_feature_dim=16,
    state_feature_dim=8,
    text_feature_dim=8,
    text_hash_buckets=64,
    time_embed_dim=8,
    hidden_dim=32,
    num_head_blocks=1,
)


def synthetic_dataset(num_episodes: int = 4, length: int = 12, size: int = 32, seed: int = 0) -> DemoDataset:
    """Episodes whose actions ramp from the state toward a per-episode goal that the front image encodes."""
    rng = np.random.default_rng(seed)
    images, states, actions, ep, ends = [], [], [], [], []
    total = 0
    for e in range(num_episodes):
        goal = rng.uniform(-1, 1, 7).astype(np.float32)
        ramp = np.linspace(0, 1, length, dtype=np.float32)[:, None]
        state = (ramp * goal).astype(np.float32)
        action = np.vstack([state[1:], goal[None]])
        img = np.zeros((length, 2, size, size, 3), np.uint8)
        img[:, 0, :, :, 0] = int(127 + 120 * goal[0])
        img[:, 1] = rng.integers(0, 255, (length, size, size, 3), dtype=np.uint8)
        images.append(img)
        states.append(state)
        actions.append(action)
        total += length
        ep.append(np.full(length, e))
        ends.append(total)
    return DemoDataset(
        images=np.concatenate(images),
        state=np.concatenate(states),
        action=np.concatenate(actions),
        episode_of_frame=np.concatenate(ep),
        episode_end=np.array(ends),
        instructions=["put the carrot in the pot", "stack the tape"] * (num_episodes // 2),
        tasks=["place_carrot", "stack_tape"] * (num_episodes // 2),
        camera_names=("front", "wrist"),
    )


def observation(size: int = 24, instruction: str = "put the carrot in the pot") -> Observation:
    rng = np.random.default_rng(3)
    cams = {
        name: CameraFrame(rng.integers(0, 255, (size, size, 3), dtype=np.uint8), None, np.eye(3), np.eye(4))
        for name in ("front", "wrist")
    }
    return Observation(0.0, np.array([0.0, 1.2, -1.0, 0.0, 0.3, 0.0]), 0.05, cams, instruction)


@pytest.fixture(scope="module")
def tiny_trained() -> tuple[AfiFlowModel, list[float]]:
    torch.manual_seed(0)
    return train(
        synthetic_dataset(),
        AfiFlowConfig(**TINY),
        TrainConfig(steps=200, batch_size=16, warmup_steps=10, learning_rate=3e-3, num_threads=1),
    )


def test_training_makes_the_loss_fall(tiny_trained: tuple[AfiFlowModel, list[float]]) -> None:
    _, losses = tiny_trained
    assert np.mean(losses[-20:]) < 0.5 * np.mean(losses[:10])


def test_training_is_reproducible_from_the_seed() -> None:
    config = AfiFlowConfig(**TINY)
    cfg = TrainConfig(steps=5, batch_size=8, warmup_steps=2, num_threads=1)
    _, a = train(synthetic_dataset(), config, cfg)
    _, b = train(synthetic_dataset(), config, cfg)
    assert a == b


def test_relative_actions_learn_deltas_and_return_absolute_targets() -> None:
    dataset = synthetic_dataset()
    config = AfiFlowConfig(**TINY, relative_actions=True)
    model, losses = train(
        dataset,
        config,
        TrainConfig(steps=150, batch_size=16, warmup_steps=10, learning_rate=3e-3, num_threads=1),
    )
    assert np.mean(losses[-20:]) < 0.5 * np.mean(losses[:10])
    # The stored statistics are those of the deltas (the synthetic ramps move a fraction of a unit per chunk).
    assert float(model.action_std[:6].max()) < float(dataset.action[:, :6].std(0).min())
    policy = AfiFlowPolicy(AfiFlowPolicyConfig(), model=model)
    obs = observation()
    chunks = policy.sample_chunks(obs, 4, 1e-4, np.random.default_rng(0))
    moved = Observation(
        obs.time_s, obs.joint_positions_rad + 0.5, obs.gripper_opening_m, obs.cameras, obs.instruction
    )
    shifted = policy.sample_chunks(moved, 4, 1e-4, np.random.default_rng(0))
    # Same images, joints 0.5 rad further: the absolute targets follow the joints (the deltas differ only
    # by what the state encoder makes of the new joints).
    assert np.abs(shifted[:, :, :6] - chunks[:, :, :6] - 0.5).mean() < 0.25


def test_noise_std_controls_sample_diversity(tiny_trained: tuple[AfiFlowModel, list[float]]) -> None:
    policy = AfiFlowPolicy(AfiFlowPolicyConfig(), model=tiny_trained[0])
    obs = observation()
    wide = policy.sample_chunks(obs, 8, 1.5, np.random.default_rng(0))
    narrow = policy.sample_chunks(obs, 8, 1e-4, np.random.default_rng(0))
    assert wide.shape == narrow.shape == (8, 6, 7)
    wide_spread, narrow_spread = np.ptp(wide, axis=0).max(), np.ptp(narrow, axis=0).max()
    assert wide_spread > 0.05
    # The sampler is a smooth map of the noise: 1e-4 noise spreads the chunks 4 orders of magnitude less.
    assert narrow_spread < 1e-2 * wide_spread


def test_sampling_is_reproducible_from_the_callers_rng(
    tiny_trained: tuple[AfiFlowModel, list[float]],
) -> None:
    policy = AfiFlowPolicy(AfiFlowPolicyConfig(), model=tiny_trained[0])
    a = policy.sample_chunks(observation(), 4, 1.0, np.random.default_rng(5))
    b = policy.sample_chunks(observation(), 4, 1.0, np.random.default_rng(5))
    c = policy.sample_chunks(observation(), 4, 1.0, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_checkpoint_round_trip(tmp_path: Path, tiny_trained: tuple[AfiFlowModel, list[float]]) -> None:
    model = tiny_trained[0]
    save_pretrained(model, tmp_path / "f32", storage_dtype=torch.float32)
    assert json.loads((tmp_path / "f32" / "config.json").read_text())["type"] == "afi_flow"
    loaded = from_pretrained(tmp_path / "f32")
    for key, value in model.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[key], value)
    assert loaded.action_std.abs().sum() > 0 and not torch.allclose(loaded.action_std, torch.ones(7))
    # The default float16 storage: half the bytes, float32 statistics, weights back to within float16 rounding.
    save_pretrained(model, tmp_path / "f16")
    stored = load_file(str(tmp_path / "f16" / "model.safetensors"))
    assert stored["action_mean"].dtype == torch.float32
    assert {v.dtype for k, v in stored.items() if k.endswith(".weight")} == {torch.float16}
    sizes = [(tmp_path / d / "model.safetensors").stat().st_size for d in ("f16", "f32")]
    assert sizes[0] < 0.6 * sizes[1]
    half = from_pretrained(tmp_path / "f16")
    for key, value in model.state_dict().items():
        assert half.state_dict()[key].dtype == value.dtype
        torch.testing.assert_close(half.state_dict()[key], value, rtol=2e-3, atol=1e-4)


def test_mismatched_checkpoint_raises_a_clear_error(tmp_path: Path) -> None:
    save_pretrained(AfiFlowModel(AfiFlowConfig(**TINY)), tmp_path)
    values = json.loads((tmp_path / "config.json").read_text())
    values["hidden_dim"] = 48
    (tmp_path / "config.json").write_text(json.dumps(values))
    with pytest.raises(CheckpointError, match="does not match.*of another shape"):
        from_pretrained(tmp_path)
    values["num_head_blocks"] = 2
    values["hidden_dim"] = 32
    (tmp_path / "config.json").write_text(json.dumps(values))
    with pytest.raises(CheckpointError, match="missing"):
        from_pretrained(tmp_path)
    with pytest.raises(CheckpointError, match="does not exist"):
        from_pretrained(tmp_path / "nowhere")
    (tmp_path / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(CheckpointError, match="cannot read"):
        from_pretrained(tmp_path)


def test_config_validation_names_the_problem() -> None:
    with pytest.raises(ValueError, match="n_action_steps"):
        AfiFlowConfig(chunk_length=4, n_action_steps=5)
    with pytest.raises(ValueError, match="image_size_px"):
        AfiFlowConfig(image_size_px=40)
    with pytest.raises(ValueError, match="device"):
        AfiFlowPolicyConfig(device="gpu")
    with pytest.raises(ValueError, match="unknown AfiFlow config keys"):
        AfiFlowConfig.from_dict({"hiden_dim": 3})


def test_instruction_hash_is_stable_and_separates_tasks() -> None:
    a = instruction_token_ids("Put the carrot in the pot.", 1024)
    np.testing.assert_array_equal(a, instruction_token_ids("put the carrot in the pot", 1024))
    assert set(a) != set(instruction_token_ids("put the pen in the holder", 1024))


def test_missing_camera_is_reported(tiny_trained: tuple[AfiFlowModel, list[float]]) -> None:
    policy = AfiFlowPolicy(AfiFlowPolicyConfig(), model=tiny_trained[0])
    obs = observation()
    del obs.cameras["wrist"]
    with pytest.raises(ValueError, match="camera 'wrist'"):
        policy.sample_chunks(obs, 2, 1.0, np.random.default_rng(0))


def test_demo_files_round_trip_and_chunks_pad_at_episode_end(tmp_path: Path) -> None:
    records = []
    for seed, n in ((0, 5), (1, 3)):
        records.append(
            EpisodeRecord(
                task="place_carrot",
                condition="id",
                seed=seed,
                instruction="put the carrot in the pot",
                images={c: np.full((n, 16, 16, 3), seed, np.uint8) for c in ("front", "wrist")},
                state=np.arange(n * 7, dtype=np.float32).reshape(n, 7),
                action=np.arange(n * 7, dtype=np.float32).reshape(n, 7) + 100 * seed,
                success=True,
                reason="ok",
            )
        )
        save_episode(records[-1], tmp_path)
    index = {
        "format": FORMAT,
        "fps": 10.0,
        "image_size_px": 16,
        "camera_names": ["front", "wrist"],
        "episodes": [
            {"file": r.file_name, "task": r.task, "seed": r.seed, "instruction": r.instruction}
            for r in records
        ],
    }
    (tmp_path / "index.json").write_text(json.dumps(index))
    ds = load_demonstrations(tmp_path)
    assert ds.images.shape == (8, 2, 16, 16, 3) and ds.images[5:].max() == 1
    np.testing.assert_array_equal(ds.episode_end, [5, 8])
    np.testing.assert_array_equal(ds.chunk_indices(np.array([3, 6]), 4), [[3, 4, 4, 4], [6, 7, 7, 7]])


def test_registry_builds_the_plugin_from_a_checkpoint(tmp_path: Path) -> None:
    from afi_bt.registry import default_registry

    save_pretrained(AfiFlowModel(AfiFlowConfig(**TINY)), tmp_path)
    policy = default_registry().create(
        "vla", "afi_flow", {"checkpoint_path": str(tmp_path), "n_action_steps": 2}
    )
    assert isinstance(policy, VLABackbone)
    assert policy.chunk_length == 6 and policy.n_action_steps == 2


@pytest.mark.skipif(
    not (DEFAULT_CHECKPOINT_DIR / "model.safetensors").is_file(), reason="no shipped checkpoint"
)
def test_shipped_checkpoint_returns_finite_chunks() -> None:
    policy = AfiFlowPolicy()
    obs = observation(size=64)
    chunks = policy.sample_chunks(obs, 8, 1.5, np.random.default_rng(0))
    assert chunks.shape == (8, policy.chunk_length, 7)
    assert np.isfinite(chunks).all()


def test_training_command_records_in_two_processes_and_writes_a_checkpoint(tmp_path: Path) -> None:
    from afi_bt.plugins.vla.afi_flow.train_afi_flow import main

    out = tmp_path / "ckpt"
    args = ["--out", str(out), "--tasks", "stack_tape", "remove_lid", "--demos-per-task", "1", "--steps", "3"]
    args += ["--batch-size", "4", "--image-size", "32", "--threads", "1", "--record-workers", "2"]
    assert main([*args, "--task-demos", "stack_tape=2", "--local-fraction", "0.5", "--no-progress"]) == 0
    info = json.loads((out / "train_info.json").read_text())
    assert (info["episodes"], info["tasks"]) == (3, ["remove_lid", "stack_tape"])
    index = json.loads((out / "demos" / "index.json").read_text())
    assert index["settings"]["local_fraction"] == 0.5
    assert from_pretrained(out).config.image_size_px == 32


def test_training_command_rejects_a_malformed_task_count(capsys: pytest.CaptureFixture[str]) -> None:
    from afi_bt.plugins.vla.afi_flow.train_afi_flow import main

    with pytest.raises(SystemExit):
        main(["--out", "unused", "--task-demos", "pen=240"])
    assert "expected TASK=N with TASK one of place_carrot" in capsys.readouterr().err
