"""Point-cloud utilities off the SAF's hot path: voxel downsampling, statistical outlier removal, PLY files."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from afi_bt.types import FloatArray


def voxel_downsample(points_m: FloatArray, voxel_size_m: float) -> NDArray[np.float32]:
    """One point per occupied cube of `voxel_size_m`: the mean of the points in it (open3d's semantics).

    Returns (Q, 3) float32, ordered by voxel key.
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if not voxel_size_m > 0:
        raise ValueError(f"voxel_size_m must be > 0 m, got {voxel_size_m}")
    if len(p) == 0:
        return np.zeros((0, 3), dtype=np.float32)
    # open3d anchors its voxel grid half a voxel below the cloud's minimum; so do we, to give the same cubes.
    keys = np.floor((p - (p.min(axis=0) - 0.5 * voxel_size_m)) / voxel_size_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, p)
    return (sums / counts[:, None]).astype(np.float32)


def remove_statistical_outliers(
    points_m: FloatArray, num_neighbors: int = 20, std_ratio: float = 2.0
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Drop points whose mean distance to their `num_neighbors` nearest neighbours is unusually large.

    A point is kept when its mean neighbour distance is at most mean + std_ratio * std over the cloud (the
    rule of open3d's `remove_statistical_outlier` and PCL's filter). Useful on a target cloud, whose mask
    edges pick up "flying pixels" of the background that would pull the centroid.

    Returns:
        (kept points (Q, 3) float32, (P,) bool mask of the kept input points).
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if num_neighbors < 1 or not std_ratio > 0:
        raise ValueError(f"num_neighbors must be >= 1 and std_ratio > 0, got {num_neighbors} and {std_ratio}")
    if len(p) <= num_neighbors:
        return p.astype(np.float32), np.ones(len(p), dtype=bool)
    distances, _ = cKDTree(p).query(p, k=num_neighbors + 1)
    mean_distance = distances[:, 1:].mean(axis=1)
    keep = mean_distance <= mean_distance.mean() + std_ratio * mean_distance.std()
    return p[keep].astype(np.float32), keep


_PLY_TYPES: dict[str, str] = {
    "float": "<f4",
    "float32": "<f4",
    "double": "<f8",
    "float64": "<f8",
    "uchar": "u1",
    "uint8": "u1",
    "char": "i1",
    "int8": "i1",
    "ushort": "<u2",
    "uint16": "<u2",
    "short": "<i2",
    "int16": "<i2",
    "uint": "<u4",
    "uint32": "<u4",
    "int": "<i4",
    "int32": "<i4",
}


def write_ply(
    path: str | os.PathLike[str], points_m: FloatArray, colors: NDArray[np.uint8] | None = None
) -> None:
    """Write points (P, 3) (and optional (P, 3) uint8 RGB) as a binary little-endian PLY file."""
    p = np.asarray(points_m, dtype=np.float32).reshape(-1, 3)
    fields: list[tuple[str, str]] = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(p)}"]
    header += ["property float x", "property float y", "property float z"]
    if colors is not None:
        c = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
        if len(c) != len(p):
            raise ValueError(f"got {len(c)} colours for {len(p)} points")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header.append("end_header")
    data = np.empty(len(p), dtype=fields)
    data["x"], data["y"], data["z"] = p[:, 0], p[:, 1], p[:, 2]
    if colors is not None:
        data["red"], data["green"], data["blue"] = c[:, 0], c[:, 1], c[:, 2]
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(data.tobytes())


def read_ply(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read the vertices of an ASCII or binary little-endian PLY file (scalar vertex properties only).

    Returns:
        {"points_m": (P, 3) float32} plus "colors": (P, 3) uint8 when the file has red/green/blue.
    """
    with open(path, "rb") as fh:
        if fh.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a PLY file (no 'ply' magic line)")
        fmt, count, props, element = "", 0, [], None
        while True:
            line = fh.readline()
            if not line:
                raise ValueError(f"{path}: PLY header has no end_header")
            words = line.decode("ascii").split()
            if not words or words[0] == "comment":
                continue
            if words[0] == "end_header":
                break
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                element = words[1]
                if element == "vertex":
                    count = int(words[2])
            elif words[0] == "property" and element == "vertex":
                if words[1] == "list" or words[1] not in _PLY_TYPES:
                    raise ValueError(f"{path}: unsupported vertex property {' '.join(words[1:])}")
                props.append((words[2], _PLY_TYPES[words[1]]))
        if fmt == "binary_little_endian":
            data = np.frombuffer(fh.read(count * np.dtype(props).itemsize), dtype=props, count=count)
        elif fmt == "ascii":
            rows = np.loadtxt(fh, max_rows=count, ndmin=2)
            data = np.empty(count, dtype=props)
            for column, (name, _) in enumerate(props):
                data[name] = rows[:, column]
        else:
            raise ValueError(f"{path}: unsupported PLY format {fmt!r} (ascii or binary_little_endian)")
    names = {name for name, _ in props}
    if not {"x", "y", "z"} <= names:
        raise ValueError(f"{path}: vertices lack x, y, z")
    out: dict[str, Any] = {"points_m": np.stack([data["x"], data["y"], data["z"]], axis=1).astype(np.float32)}
    if {"red", "green", "blue"} <= names:
        out["colors"] = np.stack([data["red"], data["green"], data["blue"]], axis=1).astype(np.uint8)
    return out
