"""Tests of demonstration recording (DART-style perturbation) and of the conversion to a LeRobotDataset v3."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from afi_bt.kinematics.piper_description import PIPER_HOME_RAD
from afi_bt.plugins.vla.demos import (
    FORMAT,
    DemoRecordingConfig,
    EpisodeRecord,
    record_episode,
    save_episode,
    to_lerobot_dataset,
)
from afi_bt.testing.doubles import DoubleRobot, DoubleRobotConfig, DoubleVLA
from afi_bt.types import EpisodeSpec


def _record(perturbation_rad: float) -> tuple[EpisodeRecord, np.ndarray]:
    robot = DoubleRobot(DoubleRobotConfig(succeed_after_steps=30))
    config = DemoRecordingConfig(
        camera_names=("front",),
        image_size_px=16,
        settle_steps=0,
        perturbation_rad=perturbation_rad,
        perturbed_fraction=1.0,
    )
    record = record_episode(robot, DoubleVLA(), EpisodeSpec(), config, np.random.default_rng(0))
    sent = np.array([targets for targets, _ in robot.sent])
    return record, sent


def test_perturbed_recording_executes_noisy_targets_but_records_the_experts() -> None:
    clean, clean_sent = _record(0.0)
    assert clean.success and len(clean.action) == 30
    np.testing.assert_array_equal(clean_sent, clean.action[:, :6])
    noisy, noisy_sent = _record(0.05)
    offset = noisy_sent - noisy.action[:, :6]
    assert 0.01 < offset.std() < 0.1 and np.abs(offset).max() < 0.3
    # The double expert holds where the arm is: each label is the measured state, never the noisy target.
    np.testing.assert_allclose(noisy.action[:, :6], noisy.state[:, :6])


@pytest.mark.slow
def test_conversion_to_lerobot_dataset_reads_back(tmp_path: Path) -> None:
    pytest.importorskip("datasets", reason="needs lerobot[dataset]")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    demos = tmp_path / "demos"
    demos.mkdir()
    rng = np.random.default_rng(0)
    entries = []
    for seed, n in ((0, 4), (1, 3)):
        record = EpisodeRecord(
            task="place_carrot",
            condition="id",
            seed=seed,
            instruction="put the carrot in the pot",
            images={c: rng.integers(0, 255, (n, 32, 32, 3), dtype=np.uint8) for c in ("front", "wrist")},
            state=rng.standard_normal((n, 7)).astype(np.float32),
            action=rng.standard_normal((n, 7)).astype(np.float32),
            success=True,
            reason="ok",
        )
        save_episode(record, demos)
        entries.append(
            {"file": record.file_name, "task": record.task, "seed": seed, "instruction": record.instruction}
        )
    index = {
        "format": FORMAT,
        "fps": 10.0,
        "image_size_px": 32,
        "camera_names": ["front", "wrist"],
        "episodes": entries,
    }
    (demos / "index.json").write_text(json.dumps(index))
    to_lerobot_dataset(demos, tmp_path / "lerobot", repo_id="local/test")
    dataset = LeRobotDataset("local/test", root=tmp_path / "lerobot")
    assert len(dataset) == 7 and dataset.meta.total_episodes == 2
    frame = dataset[5]
    assert frame["task"] == "put the carrot in the pot"
    assert tuple(frame["observation.images.wrist"].shape) == (3, 32, 32)
    with np.load(demos / entries[1]["file"]) as data:
        np.testing.assert_allclose(frame["action"].numpy(), data["action"][1], rtol=1e-6)


def test_start_pose_jitter_moves_the_arm_off_home_before_recording() -> None:
    robot = DoubleRobot(DoubleRobotConfig(succeed_after_steps=40))
    config = DemoRecordingConfig(
        camera_names=("front",),
        image_size_px=16,
        settle_steps=0,
        start_pose_jitter_rad=0.2,
        perturbed_fraction=1.0,
        start_pose_ticks=5,
    )
    record = record_episode(robot, DoubleVLA(), EpisodeSpec(), config, np.random.default_rng(1))
    first = record.state[0, :6] - PIPER_HOME_RAD
    assert 0.02 < np.abs(first).max() <= 0.2
    # The unrecorded ticks that drove it there are not in the episode.
    assert len(robot.sent) == len(record.action) + 5


def test_recording_refuses_a_driver_with_another_reset_jitter(tmp_path: Path) -> None:
    from afi_bt.plugins.vla.demos import record_demonstrations

    class JitteredDouble(DoubleRobot):
        def __init__(self) -> None:
            super().__init__()
            self.config.reset_jitter_m = 0.01  # type: ignore[attr-defined]

    config = DemoRecordingConfig(camera_names=("front",), image_size_px=16, reset_jitter_m=0.025)
    with pytest.raises(ValueError, match="reset_jitter_m=0.01 but the recording asks for 0.025"):
        record_demonstrations(tmp_path, config, JitteredDouble, DoubleVLA)
