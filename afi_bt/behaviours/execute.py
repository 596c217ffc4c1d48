"""ExecuteVLA: the policy drives; query it for a chunk when the last one is used up, send the next step."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from afi_bt.behaviours.base import AFIBehaviour
from afi_bt.context import plugin_ref
from afi_bt.types import Observation


@dataclass
class ExecuteVLAParams:
    """Parameters of ExecuteVLA.

    Attributes:
        vla: the VLA plugin instance that drives.
        n_action_steps: steps of each chunk executed before the policy is queried again (open-loop horizon).
        noise_std: initial noise of flow policies while driving (1.0 = the training distribution).
    """

    vla: str = plugin_ref("vla", "vla")
    n_action_steps: int = 8
    noise_std: float = 1.0

    def __post_init__(self) -> None:
        if self.n_action_steps < 1:
            raise ValueError(f"n_action_steps must be at least 1, got {self.n_action_steps}")
        if self.noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {self.noise_std}")


class ExecuteVLA(AFIBehaviour):
    """Let the VLA drive: one step of its current chunk per tick, a new chunk every n_action_steps.

    RUNNING while the episode runs; FAILURE without an observation or when the policy returns a malformed chunk.
    Preempted by the intervention, it drops the rest of its chunk and queries afresh when it resumes.
    """

    Params = ExecuteVLAParams
    READS = {"observation": "latest Observation"}
    WRITES = {"action": "(7,) the action for this tick", "vla_chunk": "(H, 7) the chunk being executed"}

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._queue: deque[np.ndarray] = deque()
        self._queries = 0

    def reset_episode(self) -> None:
        self._queue.clear()
        self._queries = 0

    def update(self) -> Status:
        observation: Observation | None = self.read("observation")
        if observation is None:
            self.say("no observation yet")
            return Status.FAILURE
        if not self._queue:
            vla = self.context.plugin(self.params.vla, "vla")
            chunks = np.asarray(vla.sample_chunks(observation, 1, self.params.noise_std, self.context.rng))
            if chunks.ndim != 3 or chunks.shape[0] != 1 or chunks.shape[2] != 7:
                self.say(f"VLA '{self.params.vla}' returned shape {chunks.shape}, expected (1, H, 7)")
                return Status.FAILURE
            self.bb.vla_chunk = chunks[0]
            self._queue.extend(chunks[0, : self.params.n_action_steps])
            self._queries += 1
        action = self._queue.popleft()
        self.bb.action = action
        self.say(f"VLA step ({len(self._queue)} left of chunk {self._queries}), gripper {action[6]:.3f} m")
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self._queue.clear()
