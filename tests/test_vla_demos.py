"""Tests of demonstration recording (DART-style perturbation) and of the conversion to a LeRobotDataset v3."""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from afi_bt.kinematics.piper_description import PIPER_HOME_RAD
from afi_bt.plugins.vla.demos import (
    FORMAT,
    DemoRecordingConfig,
    EpisodeRecord,
    _uniform_in_disc,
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


def test_a_local_skill_episode_lays_the_task_out_elsewhere_and_starts_near_the_object() -> None:
    from afi_bt.plugins.vla.demos import pick_position
    from afi_bt.robots.sim_piper.expert import SimExpert, tcp_pose
    from afi_bt.robots.sim_piper.sim_piper import SimPiper
    from afi_bt.robots.sim_piper.tasks import build_scene_spec

    driver = SimPiper()
    config = DemoRecordingConfig(image_size_px=16, local_fraction=1.0, max_steps=28, settle_steps=0)
    try:
        spec = EpisodeSpec("stack_tape", "id", 4)
        record = record_episode(driver, SimExpert(), spec, config, np.random.default_rng(2))
        shift = np.asarray(record.layout_shift_m)
        assert record.local and 0.0 < np.linalg.norm(shift) <= config.local_layout_shift_m
        nominal = np.asarray(build_scene_spec("stack_tape", "id", 4).pick.position_m)
        tape = pick_position(driver.get_observation().extras)
        assert tape is not None
        np.testing.assert_allclose(tape[:2], nominal[:2] + shift, atol=0.005)
        # The first recorded frame is already near the object (the drive there is not recorded), tool down.
        tcp = tcp_pose(record.state[0, :6].astype(float))
        offset = tcp[:3, 3] - tape
        assert np.hypot(offset[0], offset[1]) <= config.local_start_xy_m + 0.01
        assert config.local_start_height_m[0] - 0.01 <= offset[2] <= config.local_start_height_m[1] + 0.01
        assert tcp[2, 2] < -0.95
        assert len(record.action) == 28 - config.local_start_ticks - 5  # the drive there counts
    finally:
        driver.disconnect()


def test_without_local_skill_episodes_the_cache_key_is_unchanged() -> None:
    # Caches recorded before local-skill episodes existed must stay valid.
    assert not any(k.startswith("local") for k in DemoRecordingConfig().key())
    assert DemoRecordingConfig(local_fraction=0.5).key()["local_fraction"] == 0.5


def _double_config() -> DemoRecordingConfig:
    return DemoRecordingConfig(
        tasks=("place_carrot", "slot_pen"), demos_per_task=2, camera_names=("front",), image_size_px=16
    )


def test_recording_in_two_processes_gives_the_same_index_as_in_one(tmp_path: Path) -> None:
    from afi_bt.plugins.vla.demos import record_demonstrations

    make_robot = partial(DoubleRobot, DoubleRobotConfig(succeed_after_steps=6))
    for workers in (1, 2):
        record_demonstrations(
            tmp_path / str(workers), _double_config(), make_robot, DoubleVLA, workers=workers
        )
    one, two = (json.loads((tmp_path / w / "index.json").read_text()) for w in ("1", "2"))
    assert one == two
    assert [e["task"] for e in one["episodes"]] == ["place_carrot"] * 2 + ["slot_pen"] * 2
    assert sorted(p.name for p in (tmp_path / "2").iterdir()) == sorted(
        ["index.json"] + [e["file"] for e in one["episodes"]]
    )  # no shard left behind


def test_a_per_task_count_grows_a_cache_by_that_task_only(tmp_path: Path) -> None:
    from dataclasses import replace

    from afi_bt.plugins.vla.demos import record_demonstrations

    make_robot = partial(DoubleRobot, DoubleRobotConfig(succeed_after_steps=6))
    record_demonstrations(tmp_path, _double_config(), make_robot, DoubleVLA)
    before = json.loads((tmp_path / "index.json").read_text())["episodes"]
    record_demonstrations(
        tmp_path, replace(_double_config(), task_demos={"slot_pen": 3}), make_robot, DoubleVLA, workers=2
    )
    after = json.loads((tmp_path / "index.json").read_text())["episodes"]
    assert [e["task"] for e in after] == ["place_carrot"] * 2 + ["slot_pen"] * 3
    # The first four episodes are reused, not recorded again.
    assert [e for e in after if e not in before] == [after[-1]]


def test_an_interrupted_worker_recording_resumes_from_its_shards(tmp_path: Path) -> None:
    from afi_bt.plugins.vla.demos import record_demonstrations

    def robot() -> DoubleRobot:
        return DoubleRobot(DoubleRobotConfig(succeed_after_steps=6))

    config = _double_config()
    record_demonstrations(tmp_path, config, robot, DoubleVLA)
    index = json.loads((tmp_path / "index.json").read_text())
    # What a crash of a two-worker recording leaves: one shard per task, no merged index.
    for task in config.tasks:
        shard = dict(index, episodes=[e for e in index["episodes"] if e["task"] == task], failed=[])
        (tmp_path / f"index.{task}.json").write_text(json.dumps(shard))
    (tmp_path / "index.json").unlink()
    stamps = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.npz")}
    robots: list[DoubleRobot] = []

    def counted() -> DoubleRobot:
        robots.append(robot())
        return robots[-1]

    record_demonstrations(tmp_path, config, counted, DoubleVLA)
    assert json.loads((tmp_path / "index.json").read_text())["episodes"] == index["episodes"]
    assert all(not r.sent for r in robots)  # nothing recorded again
    assert {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.npz")} == stamps


def test_attempts_scale_with_the_episodes_wanted() -> None:
    # Local-skill episodes fail more often (a start near the pen can knock it away); 200 fixed was too few for 160.
    config = DemoRecordingConfig(demos_per_task=160, task_demos={"slot_pen": 240})
    assert config.attempts_for("place_carrot") == 480 and config.attempts_for("slot_pen") == 720
    assert DemoRecordingConfig(demos_per_task=5, max_attempts_per_task=7).attempts_for("slot_pen") == 7
    with pytest.raises(ValueError, match="max_attempts_per_task"):
        DemoRecordingConfig(demos_per_task=5, max_attempts_per_task=4)
    with pytest.raises(ValueError, match="max_attempts_per_task"):
        DemoRecordingConfig(demos_per_task=5, max_attempts_per_task=7, task_demos={"slot_pen": 8})


def test_per_task_counts_name_recorded_tasks_and_are_positive() -> None:
    config = DemoRecordingConfig(
        tasks=("slot_pen", "stack_tape"), demos_per_task=3, task_demos={"slot_pen": 6}
    )
    assert (config.demos_for("slot_pen"), config.demos_for("stack_tape")) == (6, 3)
    assert config.key() == DemoRecordingConfig(tasks=("slot_pen", "stack_tape"), demos_per_task=3).key()
    with pytest.raises(ValueError, match="not recorded.*place_carrot"):
        DemoRecordingConfig(tasks=("slot_pen",), task_demos={"place_carrot": 6})
    with pytest.raises(ValueError, match=">= 1"):
        DemoRecordingConfig(task_demos={"slot_pen": 0})


def test_local_layout_shifts_fill_the_disc_or_the_ring_outside_the_training_layout():
    disc = np.array([_uniform_in_disc(np.random.default_rng(i), 0.16) for i in range(400)])
    ring = np.array([_uniform_in_disc(np.random.default_rng(i), 0.16, 0.08) for i in range(400)])
    assert np.hypot(*disc.T).max() <= 0.16 and np.hypot(*disc.T).min() < 0.04
    assert np.all((np.hypot(*ring.T) >= 0.08 - 1e-12) & (np.hypot(*ring.T) <= 0.16 + 1e-12))
    # Without a ring the draws are those of the disc sampler before the ring existed.
    rng = np.random.default_rng(7)
    angle, radius = rng.uniform(0, 2 * np.pi), 0.16 * np.sqrt(rng.uniform())
    assert _uniform_in_disc(np.random.default_rng(7), 0.16) == (
        radius * np.cos(angle),
        radius * np.sin(angle),
    )
    assert "local_layout_min_shift_m" not in DemoRecordingConfig(local_fraction=0.3).key()
    assert DemoRecordingConfig(local_fraction=0.3, local_layout_min_shift_m=0.08).key()[
        "local_layout_min_shift_m"
    ]
    with pytest.raises(ValueError, match="local_layout_min_shift_m"):
        DemoRecordingConfig(local_layout_shift_m=0.1, local_layout_min_shift_m=0.2)
