"""Tests of the policy-alone evaluation loop (query a chunk, execute its head, re-query) on a fake driver."""

from __future__ import annotations

import numpy as np

from afi_bt.plugins.vla.demos import drive_near_pick, pick_position
from afi_bt.plugins.vla.evaluate import evaluate_policy, rollout
from afi_bt.types import EpisodeOutcome, EpisodeSpec, Observation


class FakeDriver:
    """A point that jumps to each commanded joint-1 target; success once joint 1 exceeds 1.0 rad."""

    control_rate_hz = 10.0

    def __init__(self) -> None:
        self.q = np.zeros(6)
        self.sent: list[float] = []

    def reset(self, episode: EpisodeSpec) -> Observation:
        self.q = np.zeros(6)
        self.sent = []
        return self.get_observation()

    def get_observation(self) -> Observation:
        return Observation(0.0, self.q.copy(), 0.0, {}, "reach", extras={"max_ticks": 50})

    def send_action(self, joint_targets_rad: np.ndarray, gripper_opening_m: float) -> None:
        self.q = np.asarray(joint_targets_rad, dtype=float).copy()
        self.sent.append(float(self.q[0]))

    def wait_for_next_tick(self) -> None:
        pass

    def outcome(self) -> EpisodeOutcome:
        return EpisodeOutcome(bool(self.q[0] > 1.0), f"joint 1 at {self.q[0]:.2f} rad")


class RampPolicy:
    """Each chunk ramps joint 1 up by `step_rad` per step from the observed angle."""

    chunk_length = 5

    def __init__(self, step_rad: float) -> None:
        self.step_rad = step_rad
        self.queries = 0

    def reset(self) -> None:
        self.queries = 0

    def sample_chunks(
        self, observation: Observation, num_samples: int, noise_std: float, rng: np.random.Generator
    ) -> np.ndarray:
        self.queries += 1
        chunk = np.zeros((num_samples, self.chunk_length, 7))
        chunk[:, :, 0] = observation.joint_positions_rad[0] + self.step_rad * np.arange(
            1, self.chunk_length + 1
        )
        return chunk


def test_rollout_executes_the_chunk_head_and_stops_on_success() -> None:
    driver, policy = FakeDriver(), RampPolicy(0.1)
    result = rollout(driver, policy, EpisodeSpec("t", "id", 0), n_action_steps=2)
    # 0.1 rad a tick: joint 1 passes 1.0 rad at tick 11, after 6 queries of 2 executed steps each.
    assert result.success and result.steps == 11 and policy.queries == 6
    np.testing.assert_allclose(driver.sent, 0.1 * np.arange(1, 12))
    assert result.eef_path_m.shape == (12, 3)


def test_evaluation_counts_failures_at_the_episode_length() -> None:
    cell = evaluate_policy(FakeDriver(), RampPolicy(0.01), "t", "id", seeds=[0, 1, 2], n_action_steps=3)
    assert (cell.trials, cell.successes) == (3, 0)
    assert all(r.steps == 50 for r in cell.rollouts)
    assert cell.as_json()["reasons"][0] == "joint 1 at 0.50 rad"


def test_drive_near_pick_puts_the_tcp_where_asked() -> None:
    from afi_bt.robots.sim_piper.sim_piper import SimPiper

    driver = SimPiper()
    try:
        obs = driver.reset(EpisodeSpec("place_carrot", "position", 3))
        carrot = pick_position(obs.extras)
        assert carrot is not None
        obs = drive_near_pick(driver, obs, np.array([0.02, -0.01, 0.08]))
        tcp = np.asarray(obs.extras["tcp_position_m"])
        np.testing.assert_allclose(tcp, carrot + [0.02, -0.01, 0.08], atol=0.015)
    finally:
        driver.disconnect()
