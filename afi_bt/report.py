"""Figures of one run directory: SAF cost along the episode (paper Fig. 5) and the probed candidates (Fig. 4)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def read_ticks(run_dir: Path) -> list[dict[str, Any]]:
    """The tick log of `run_dir`; a torn last line (the run was killed mid-write) is skipped."""
    ticks = []
    with open(Path(run_dir) / "ticks.jsonl", encoding="utf-8") as f:
        for line in f:
            try:
                ticks.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return ticks


def write_report(run_dir: Path) -> list[Path]:
    """Write saf_cost.png and candidates.png (when there was an intervention) into `run_dir`; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    ticks = read_ticks(run_dir)
    if not ticks:
        return []
    written = []
    steps = np.array([t["step"] for t in ticks])
    cost = np.array([np.nan if t["saf_cost"] is None else t["saf_cost"] for t in ticks])
    events = [e for t in ticks for e in t["events"]]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(steps, cost, color="tab:blue", label="SAF cost at the EEF")
    for e in events:
        style = {
            "trap": ("tab:red", "trap"),
            "stage": ("tab:green", "stage"),
            "commit": ("tab:purple", "commit"),
        }
        if e["kind"] in style:
            color, label = style[e["kind"]]
            ax.axvline(e["step"], color=color, linestyle="--", alpha=0.7, label=label)
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), loc="upper right", fontsize=8)
    ax.set_xlabel("control step")
    ax.set_ylabel("SAF cost (lower = better)")
    ax.set_ylim(0, 1.05)
    ax.set_title("SAF cost along the episode")
    fig.tight_layout()
    path = run_dir / "saf_cost.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    winners = [e for e in events if e["kind"] == "winner"]
    if winners:
        e = winners[-1]
        data = e["data"]
        trajectories = np.asarray(data["trajectories_m"])  # (N, K, H, 3)
        i, k = data["waypoint"], data["sample"]
        eef = np.array([t["eef_position_m"] for t in ticks if t["eef_position_m"] is not None])
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
        for ax, (a, b, names) in zip(
            axes, [(0, 1, ("x (m)", "y (m)")), (0, 2, ("x (m)", "z (m)"))], strict=True
        ):
            for traj in trajectories.reshape(-1, trajectories.shape[-2], 3):
                ax.plot(traj[:, a], traj[:, b], color="0.7", linewidth=0.7)
            best = trajectories[i, k]
            ax.plot(
                best[:, a],
                best[:, b],
                color="tab:green",
                linewidth=2.2,
                label=f"winner (cost {data['cost']:.2f})",
            )
            wp = np.asarray(data["waypoints_m"])
            ax.scatter(wp[:, a], wp[:, b], color="tab:orange", s=18, zorder=3, label="waypoints")
            if len(eef):
                ax.plot(eef[:, a], eef[:, b], color="tab:blue", linewidth=1.0, alpha=0.8, label="EEF path")
            ax.set_xlabel(names[0])
            ax.set_ylabel(names[1])
            ax.set_aspect("equal", adjustable="datalim")
        axes[0].legend(fontsize=8, loc="best")
        fig.suptitle(
            f"Probed candidates at step {e['step']}: {trajectories.shape[0]} waypoints x {trajectories.shape[1]} chunks"
        )
        fig.tight_layout()
        path = run_dir / "candidates.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
