"""Writes a PNG per task of the front (and wrist) camera under each test condition to docs/images/."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from afi_bt.robots.sim_piper.config_sim_piper import SimPiperConfig
from afi_bt.robots.sim_piper.sim_piper import SimPiper
from afi_bt.robots.sim_piper.tasks import CONDITIONS, TASKS
from afi_bt.types import EpisodeSpec

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "docs" / "images"


def render_task_grid(driver: SimPiper, task: str, seed: int = 0, wrist: bool = True) -> Image.Image:
    """One image: a column per condition, the front view on top and (optionally) the wrist view below."""
    tiles = []
    for condition in CONDITIONS:
        observation = driver.reset(EpisodeSpec(task, condition, seed))
        column = [observation.cameras["front"].rgb]
        if wrist:
            column.append(observation.cameras["wrist"].rgb)
        tile = Image.fromarray(np.concatenate(column, axis=0))
        draw = ImageDraw.Draw(tile)
        draw.rectangle((0, 0, 8 + 7 * len(condition), 14), fill=(255, 255, 255))
        draw.text((4, 2), condition, fill=(0, 0, 0))
        tiles.append(tile)
    width = sum(t.width for t in tiles)
    grid = Image.new("RGB", (width, tiles[0].height + 18), (255, 255, 255))
    x = 0
    for tile in tiles:
        grid.paste(tile, (x, 18))
        x += tile.width
    ImageDraw.Draw(grid).text((4, 4), f"{task}: {driver.scene_spec.instruction}", fill=(0, 0, 0))
    return grid


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--width", type=int, default=320, help="image width in pixels")
    parser.add_argument("--height", type=int, default=240, help="image height in pixels")
    parser.add_argument("--seed", type=int, default=0, help="episode seed of the scenes")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    config = SimPiperConfig(
        image_width=args.width,
        image_height=args.height,
        wrist_image_width=args.width,
        wrist_image_height=args.height,
        front_segmentation=False,
        front_depth=False,
    )
    driver = SimPiper(config)
    try:
        for task in TASKS:
            path = args.out / f"sim_{task}.png"
            render_task_grid(driver, task, args.seed).save(path)
            print(path)
    finally:
        driver.disconnect()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
