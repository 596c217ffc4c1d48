"""One episode from a tree file: load it, apply overrides, build plugins and behaviours, run it, keep the logs."""

from __future__ import annotations

import datetime as _dt
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import py_trees

from afi_bt.runner import EpisodeResult, TickRecord, run_episode
from afi_bt.types import EpisodeSpec

DEFAULT_TREE = "afi"
DEFAULT_TASK = "place_carrot"
DEFAULT_CONDITION = "position"
DEFAULT_MAX_STEPS = 300


def load_definition(tree: str, overrides: Sequence[str] = ()) -> Any:
    """The validated TreeDefinition of `tree` (a shipped name or a path) with `--set` overrides applied."""
    from afi_bt.treefile import apply_overrides, load_tree

    definition = load_tree(tree)
    return apply_overrides(definition, list(overrides)) if overrides else definition


def episode_spec(definition: Any, task: str | None, condition: str | None, seed: int | None) -> EpisodeSpec:
    """The episode to run: the command line first, then the tree's `episode:` section, then the defaults."""
    settings = definition.episode
    return EpisodeSpec(
        task=task or settings.get("task") or DEFAULT_TASK,
        condition=condition or settings.get("condition") or DEFAULT_CONDITION,
        seed=seed if seed is not None else (settings.get("seed") or 0),
        instruction=settings.get("instruction"),
    )


def default_run_dir(root: Path, tree_name: str, episode: EpisodeSpec) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    return root / f"{stamp}_{tree_name}_{episode.task}_{episode.condition}_s{episode.seed}"


def run_tree_episode(
    definition: Any,
    episode: EpisodeSpec,
    run_dir: Path | None,
    max_steps: int | None = None,
    on_tick: Callable[[TickRecord, py_trees.behaviour.Behaviour], None] | None = None,
    built: Any = None,
) -> EpisodeResult:
    """Build `definition` (unless `built` is given, to reuse plugins across episodes) and run one episode."""
    from afi_bt.treefile import build_tree

    if built is None:
        built = build_tree(definition, rng=np.random.default_rng(episode.seed))
    else:
        built.context.rng = np.random.default_rng(episode.seed)
    robot = built.context.plugin(robot_instance(definition), "robot")
    steps = max_steps or definition.episode.get("max_steps") or DEFAULT_MAX_STEPS
    if run_dir is not None:
        run_dir.mkdir(parents=True, exist_ok=True)
        meta = {"tree": definition.name, "tree_file": str(definition.path), "episode": episode.__dict__}
        (run_dir / "run.json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
    return run_episode(built.root, built.context, robot, episode, steps, run_dir, on_tick=on_tick)


def robot_instance(definition: Any) -> str:
    """The robot plugin instance a tree runs on: `episode.robot`, or its only robot instance."""
    if definition.episode.get("robot"):
        return str(definition.episode["robot"])
    robots = [i for i, p in definition.plugins.items() if p.kind == "robot"]
    if len(robots) != 1:
        raise ValueError(
            f"{definition.path}: set episode.robot to one of the robot plugin instances {robots}"
            if robots
            else f"{definition.path}: the tree declares no robot plugin instance"
        )
    return robots[0]
