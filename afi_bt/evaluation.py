"""Success rates over trees x tasks x conditions x seeds, stored episode by episode so a killed run resumes."""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The simulated Piper's tasks and conditions (the command-line contract of DESIGN.md).
TASKS = ("place_carrot", "remove_lid", "slot_pen", "stack_tape")
CONDITIONS = ("id", "position", "color", "task", "background")


#: Where `afi eval` keeps its result store and tables when no --out is given.
DEFAULT_OUT = Path("runs") / "eval"


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95% Wilson score interval of a success rate (sensible at 0/n and n/n, unlike the normal one)."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True)
class EpisodeKey:
    """One episode of an evaluation: which tree (with its overrides) on which scene."""

    tree: str
    overrides: tuple[str, ...]
    task: str
    condition: str
    seed: int

    @property
    def label(self) -> str:
        return self.tree + "".join(f" --set {o}" for o in self.overrides)


@dataclass
class Cell:
    """Successes over trials for one tree on one task under one condition."""

    tree: str
    task: str
    condition: str
    trials: int
    successes: int

    @property
    def rate(self) -> float:
        return self.successes / self.trials if self.trials else float("nan")

    def as_dict(self) -> dict[str, Any]:
        low, high = wilson_interval(self.successes, self.trials)
        return {
            "tree": self.tree,
            "task": self.task,
            "condition": self.condition,
            "trials": self.trials,
            "successes": self.successes,
            "success_rate": self.rate,
            "ci95": [round(low, 4), round(high, 4)],
        }


class ResultStore:
    """An SQLite file with one row per finished episode; a row is written (and committed) the moment it ends."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._db = sqlite3.connect(path)
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS episodes (tree TEXT, task TEXT, condition TEXT, seed INTEGER, "
            "success INTEGER, steps INTEGER, interventions INTEGER, wall_s REAL, reason TEXT, "
            "PRIMARY KEY (tree, task, condition, seed))"
        )
        self._db.commit()

    def done(self) -> set[tuple[str, str, str, int]]:
        rows = self._db.execute("SELECT tree, task, condition, seed FROM episodes")
        return {(str(t), str(k), str(c), int(s)) for t, k, c, s in rows}

    def add(self, key: EpisodeKey, result: dict[str, Any]) -> None:
        # INSERT OR IGNORE: an episode that was somehow run twice still counts once.
        self._db.execute(
            "INSERT OR IGNORE INTO episodes VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (key.label, key.task, key.condition, key.seed, int(result["success"]), result["steps"],
             result["interventions"], result["wall_s"], result["reason"]),
        )  # fmt: skip
        self._db.commit()

    def cells(self, keys: Iterable[EpisodeKey]) -> list[Cell]:
        wanted: dict[tuple[str, str, str], set[int]] = {}
        for key in keys:
            wanted.setdefault((key.label, key.task, key.condition), set()).add(key.seed)
        cells = []
        for (tree, task, condition), seeds in wanted.items():
            marks = ",".join("?" * len(seeds))
            rows = self._db.execute(
                f"SELECT success FROM episodes WHERE tree=? AND task=? AND condition=? AND seed IN ({marks})",
                (tree, task, condition, *sorted(seeds)),
            ).fetchall()
            cells.append(Cell(tree, task, condition, len(rows), sum(r[0] for r in rows)))
        return cells

    def close(self) -> None:
        self._db.close()


# -- workers ------------------------------------------------------------------------------------------------------

_BUILT: dict[tuple[str, tuple[str, ...]], tuple[Any, Any]] = {}


def run_one(key: EpisodeKey, run_root: str | None = None) -> dict[str, Any]:
    """Run one episode in this process (trees and their plugins are built once per process and reused)."""
    from afi_bt.episodes import default_run_dir, load_definition, run_tree_episode
    from afi_bt.treefile import build_tree
    from afi_bt.types import EpisodeSpec

    cache_key = (key.tree, key.overrides)
    if cache_key not in _BUILT:
        definition = load_definition(key.tree, key.overrides)
        _BUILT[cache_key] = (definition, build_tree(definition))
    definition, built = _BUILT[cache_key]
    spec = EpisodeSpec(key.task, key.condition, key.seed, definition.episode.get("instruction"))
    run_dir = default_run_dir(Path(run_root), definition.name, spec) if run_root else None
    result = run_tree_episode(definition, spec, run_dir, built=built)
    return {k: getattr(result, k) for k in ("success", "steps", "interventions", "wall_s", "reason")}


def _worker(item: tuple[EpisodeKey, str | None]) -> tuple[EpisodeKey, dict[str, Any]]:
    key, run_root = item
    return key, run_one(key, run_root)


def episode_keys(
    trees: Sequence[str], tasks: Sequence[str], conditions: Sequence[str], trials: int, first_seed: int,
    overrides: Sequence[str] = (),
) -> list[EpisodeKey]:  # fmt: skip
    return [
        EpisodeKey(tree, tuple(overrides), task, condition, first_seed + i)
        for tree in trees
        for task in tasks
        for condition in conditions
        for i in range(trials)
    ]


def _init_worker() -> None:
    # One compute thread per worker process: the workers already fill the cores, and torch's own threads
    # contending with them were measured to slow the scorer's FK fifteenfold.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def _run_on_ray(
    items: list[tuple[EpisodeKey, str | None]], workers: int, address: str | None
) -> Iterator[tuple[EpisodeKey, dict[str, Any]]]:
    """Episodes as Ray tasks (one CPU each) on the cluster at `address`, or on a local instance of `workers` CPUs.

    Results come back to this process as they finish, so the store stays the single writer and a killed
    evaluation resumes exactly as a local one does.
    """
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_ray_task)
    try:
        waiting = [remote.remote(item) for item in items]
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started_here:
            ray.shutdown()


def _ray_task(item: tuple[EpisodeKey, str | None]) -> tuple[EpisodeKey, dict[str, Any]]:
    _init_worker()
    return _worker(item)


def _run_pending(
    pending: list[EpisodeKey],
    workers: int,
    run_root: str | None,
    backend: str = "local",
    address: str | None = None,
) -> Iterator[tuple[EpisodeKey, dict[str, Any]]]:
    items = [(key, run_root) for key in pending]
    if backend == "ray":
        yield from _run_on_ray(items, workers, address)
        return
    if workers <= 1:
        for item in items:
            yield _worker(item)
        return
    # Spawned workers: no state inherited from the parent (MuJoCo contexts, torch threads) to go wrong.
    with multiprocessing.get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
        yield from pool.imap_unordered(_worker, items)


def evaluate(
    trees: Sequence[str],
    tasks: Sequence[str] | None,
    conditions: Sequence[str] | None,
    trials: int,
    first_seed: int = 0,
    overrides: Sequence[str] = (),
    out: Path | None = None,
    workers: int = 1,
    progress: bool = True,
    keep_runs: bool = False,
    backend: str = "local",
    address: str | None = None,
) -> list[Cell]:
    """Run every episode not yet in `out`/results.sqlite and return the cells (stored episodes included).

    backend "local" runs `workers` processes on this machine; "ray" sends each episode to a Ray cluster
    (`address`, or a local instance of `workers` CPUs when None).
    """
    if trials < 1:
        raise ValueError(f"--trials must be at least 1, got {trials}")
    if backend not in ("local", "ray"):
        raise ValueError(f"--backend must be local or ray, got {backend!r}")
    keys = episode_keys(trees, tasks or TASKS, conditions or CONDITIONS, trials, first_seed, overrides)
    out = out or DEFAULT_OUT
    store = ResultStore(out / "results.sqlite")
    try:
        done = store.done()
        pending = [k for k in keys if (k.label, k.task, k.condition, k.seed) not in done]
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(keys), initial=len(keys) - len(pending), desc="episodes", unit="ep")
        run_root = str(out / "runs") if keep_runs else None
        for key, result in _run_pending(pending, workers, run_root, backend, address):
            store.add(key, result)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(
                    f"{key.task}/{key.condition} s{key.seed} {'ok' if result['success'] else 'fail'}"
                )
        if bar is not None:
            bar.close()
        return store.cells(keys)
    finally:
        store.close()


def _percent_with_interval(successes: int, trials: int) -> str:
    if not trials:
        return "-"
    low, high = wilson_interval(successes, trials)
    return f"{100 * successes / trials:.1f}% [{100 * low:.0f}, {100 * high:.0f}]"


def format_table(cells: Sequence[Cell], baseline: str = "baseline") -> str:
    """A Markdown table like the paper's Table 1.

    One row per (task, tree): successes/trials per condition, the average with its 95% Wilson interval and,
    where the `baseline` tree was evaluated on that task, the difference of the averages in points. Below,
    one "all tasks" row per tree sums the tasks.
    """
    conditions = [c for c in CONDITIONS if any(cell.condition == c for cell in cells)]
    conditions += sorted({cell.condition for cell in cells} - set(conditions))
    rows: dict[tuple[str, str], dict[str, Cell]] = {}
    for cell in cells:
        rows.setdefault((cell.task, cell.tree), {})[cell.condition] = cell
    trees = list(dict.fromkeys(cell.tree for cell in cells))
    tasks = list(dict.fromkeys(cell.task for cell in cells))
    if len(tasks) > 1:
        for tree in trees:
            summed: dict[str, Cell] = {}
            for condition in conditions:
                per_task = [rows[(t, tree)][condition] for t in tasks if condition in rows.get((t, tree), {})]
                if per_task:
                    summed[condition] = Cell(
                        tree,
                        "all tasks",
                        condition,
                        sum(c.trials for c in per_task),
                        sum(c.successes for c in per_task),
                    )
            rows[("all tasks", tree)] = summed

    def average(by_condition: dict[str, Cell]) -> tuple[int, int]:
        return sum(c.successes for c in by_condition.values()), sum(c.trials for c in by_condition.values())

    lines = [
        "| Task | Tree | " + " | ".join(conditions) + f" | Average | vs {baseline} |",
        "| --- | --- | " + " | ".join("---" for _ in conditions) + " | --- | --- |",
    ]
    for (task, tree), by_condition in rows.items():
        parts = []
        for condition in conditions:
            found = by_condition.get(condition)
            parts.append(f"{found.successes}/{found.trials}" if found else "-")
        total_s, total_n = average(by_condition)
        reference = rows.get((task, baseline))
        delta = "-"
        if tree != baseline and reference and total_n:
            ref_s, ref_n = average(reference)
            if ref_n:
                delta = f"{100 * (total_s / total_n - ref_s / ref_n):+.1f}"
        lines.append(
            f"| {task} | {tree} | "
            + " | ".join(parts)
            + f" | {_percent_with_interval(total_s, total_n)} | {delta} |"
        )
    return "\n".join(lines)


def write_results(out: Path, cells: Sequence[Cell]) -> list[Path]:
    """Write `results.md` (the table), `results.csv` and `results.json` (one record per cell, with the 95%
    interval) into `out`; returns the paths."""
    import csv

    out.mkdir(parents=True, exist_ok=True)
    records = [cell.as_dict() for cell in cells]
    md, csv_path, js = out / "results.md", out / "results.csv", out / "results.json"
    md.write_text(format_table(cells) + "\n")
    js.write_text(json.dumps(records, indent=2) + "\n")
    with csv_path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["tree", "task", "condition", "trials", "successes", "success_rate", "ci95_low", "ci95_high"]
        )
        for r in records:
            writer.writerow(
                [r["tree"], r["task"], r["condition"], r["trials"], r["successes"], f"{r['success_rate']:.4f}",
                 *r["ci95"]]
            )  # fmt: skip
    return [md, csv_path, js]
