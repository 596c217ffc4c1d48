"""Batched forward and inverse kinematics of the Piper arm (numpy closed-form DH, or pytorch-kinematics)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from afi_bt.kinematics.piper_description import FLANGE_TO_TCP_M, PIPER_DH, PIPER_JOINT_LIMITS_RAD
from afi_bt.kinematics.urdf import PIPER_URDF_PATH, TCP_LINK
from afi_bt.types import NUM_ARM_JOINTS, FloatArray

Backend = Literal["numpy", "torch"]
DType = Literal["float64", "float32"]

# Below this a DH cosine/sine is an artefact of cos(pi/2) in floating point: treat it as the exact zero it is,
# so the closed form skips the multiplications instead of adding 6e-17 * x.
_EXACT_ZERO = 1e-15
#: Random configurations drawn per unreached target, of which the nearest become IK restarts.
_RESTART_POOL = 1024


def _lin(c1: float, u: Any, c2: float, v: Any) -> Any:
    """c1 * u + c2 * v, skipping zero coefficients (u, v are arrays or plain floats)."""
    if c2 == 0.0:
        return u if c1 == 1.0 else c1 * u
    if c1 == 0.0:
        return v if c2 == 1.0 else c2 * v
    return c1 * u + c2 * v


def _cos_sin(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """cos and sin of an array; float64 through torch, whose SLEEF kernels are SIMD-vectorised.

    numpy vectorises float32 sin/cos but calls scalar libm for float64: 10 ns against 1 ns an element here,
    which is most of the scorer's FK time. torch's results agree with numpy's to 1 ulp.
    """
    if theta.dtype != np.float64:
        return np.cos(theta), np.sin(theta)
    import torch

    t = torch.from_numpy(np.ascontiguousarray(theta))
    return torch.cos(t).numpy(), torch.sin(t).numpy()


@dataclass(frozen=True)
class IKResult:
    """Inverse-kinematics solutions for a batch of targets.

    Attributes:
        joints_rad: (N, 6) joint positions, always within the joint limits.
        reached: (N,) True where the solution lands within the position (and tool-axis) tolerance.
        error_m: (N,) distance from the tool-centre point to the target, m.
        axis_error_rad: (N,) angle between the tool axis and the requested one (0 where none was asked).
    """

    joints_rad: FloatArray
    reached: np.ndarray
    error_m: FloatArray
    axis_error_rad: FloatArray


class PiperKinematics:
    """Forward and inverse kinematics of the Piper's tool-centre point (FLANGE_TO_TCP_M beyond the flange).

    Implements `afi_bt.interfaces.KinematicsModel`. Forward kinematics is batched over any leading shape.
    The "numpy" backend evaluates the modified-DH chain in closed form (the scorer's 4,000 configurations in
    about 0.15 ms on the 2-core CPU, against 5-12 ms through pytorch-kinematics: `python -m
    afi_bt.kinematics.bench`); the "torch" backend runs the same chain through pytorch-kinematics from the
    shipped URDF, and the tests hold both to the independent DH reference. Inverse kinematics
    is damped least squares (Levenberg-Marquardt) on the analytic Jacobian, projected onto the joint limits at
    every iteration, first from the seed, then from perturbed and random restarts for the targets the seed
    did not reach.

    Args:
        backend: "numpy" or "torch" for `forward_positions` and `forward_poses`.
        dtype: "float64" or "float32" for the forward kinematics (IK always runs in float64).
        ik_tolerance_m: a solution counts as reached when the TCP is this close to the target.
        ik_axis_tolerance_rad: when a tool axis is requested, it must also be within this angle.
        ik_axis_weight_m: metres of position error one radian of tool-axis error is worth in the solver.
        ik_max_iterations: Levenberg-Marquardt iterations per start.
        ik_restarts: extra starts for unreached targets: half near the seed, half those of 1,024 random
            in-limit configurations whose TCP lies nearest the target.
        ik_restart_spread_rad: standard deviation of the perturbation of the near-seed restarts.
        seed: seeds the restarts' generator, so that a call is reproducible whatever came before it.
    """

    def __init__(
        self,
        backend: Backend = "numpy",
        dtype: DType = "float64",
        ik_tolerance_m: float = 0.005,
        ik_axis_tolerance_rad: float = 0.1,
        ik_axis_weight_m: float = 0.1,
        ik_max_iterations: int = 100,
        ik_restarts: int = 8,
        ik_restart_spread_rad: float = 0.5,
        seed: int = 0,
    ) -> None:
        if backend not in ("numpy", "torch"):
            raise ValueError(f"backend must be 'numpy' or 'torch', got {backend!r}")
        if dtype not in ("float64", "float32"):
            raise ValueError(f"dtype must be 'float64' or 'float32', got {dtype!r}")
        self.backend = backend
        self.dtype = np.dtype(dtype)
        self.ik_tolerance_m = float(ik_tolerance_m)
        self.ik_axis_tolerance_rad = float(ik_axis_tolerance_rad)
        self.ik_axis_weight_m = float(ik_axis_weight_m)
        self.ik_max_iterations = int(ik_max_iterations)
        self.ik_restarts = int(ik_restarts)
        self.ik_restart_spread_rad = float(ik_restart_spread_rad)
        self.seed = int(seed)
        self.joint_limits_rad: FloatArray = np.array(PIPER_JOINT_LIMITS_RAD, dtype=float)
        self.flange_to_tcp_m = FLANGE_TO_TCP_M

        def snap(values: list[float]) -> list[float]:
            return [0.0 if abs(v) < _EXACT_ZERO else v for v in values]

        self._a = [link.a_m for link in PIPER_DH]
        self._d = [link.d_m for link in PIPER_DH]
        self._cos_alpha = snap([math.cos(link.alpha_rad) for link in PIPER_DH])
        self._sin_alpha = snap([math.sin(link.alpha_rad) for link in PIPER_DH])
        self._offsets = np.array([link.theta_offset_rad for link in PIPER_DH])
        self._chain: Any = None
        if self.dtype == np.float64:
            # `_cos_sin` uses torch: pay its import (about a second) here rather than in the first FK call.
            import torch  # noqa: F401
        if backend == "torch":
            self._chain = self._build_torch_chain()

    # -- forward kinematics ----------------------------------------------------------------------------------

    def forward_positions(self, joint_positions_rad: FloatArray) -> FloatArray:
        """Tool-centre-point positions (..., 3) in m, in the base frame, for joints (..., 6) in rad."""
        q = self._check_joints(joint_positions_rad)
        if self.backend == "torch":
            return self._poses_torch(q)[..., :3, 3]
        return self._positions_numpy(q)

    def forward_poses(self, joint_positions_rad: FloatArray) -> FloatArray:
        """Tool-centre-point poses (..., 4, 4) in the base frame; the tool axis (approach) is column 2."""
        q = self._check_joints(joint_positions_rad)
        if self.backend == "torch":
            return self._poses_torch(q)
        frames = self._joint_frames(q.astype(self.dtype, copy=False))
        pose = frames[..., -1, :, :].copy()
        pose[..., :3, 3] += self.flange_to_tcp_m * pose[..., :3, 2]
        return pose

    def flange_poses(self, joint_positions_rad: FloatArray) -> FloatArray:
        """Flange (link 6) poses (..., 4, 4) in the base frame: the frame of the DH check value."""
        q = self._check_joints(joint_positions_rad)
        return self._joint_frames(q.astype(self.dtype, copy=False))[..., -1, :, :]

    def _check_joints(self, joint_positions_rad: FloatArray) -> FloatArray:
        q = np.asarray(joint_positions_rad)
        if q.ndim == 0 or q.shape[-1] != NUM_ARM_JOINTS:
            raise ValueError(f"joint positions must have shape (..., {NUM_ARM_JOINTS}), got {q.shape}")
        return q

    def _positions_numpy(self, q: FloatArray) -> FloatArray:
        """Closed-form TCP positions: carry the TCP point from the flange frame back to the base, link by link.

        Each link maps a point p of frame i to frame i-1 as RotX(alpha) (TransX(a) (RotZ(theta) (p + d z))).
        Working on the point rather than on 4x4 matrices needs only the products that involve it, and
        separate coordinate arrays keep every operation a contiguous elementwise one.
        """
        batch = q.shape[:-1]
        # Joint 6 turns about the flange axis, on which the TCP lies: its angle never matters here.
        moving = NUM_ARM_JOINTS - 1
        theta = np.empty((moving, *batch), dtype=self.dtype)
        offsets = self._offsets[:moving].reshape((-1,) + (1,) * len(batch))
        np.add(np.moveaxis(q[..., :moving], -1, 0), offsets, out=theta)
        cos, sin = _cos_sin(theta)
        # The TCP lies on the flange z axis, which joint 6 rotates about: it starts as plain numbers.
        x: Any = 0.0
        y: Any = 0.0
        z: Any = self.flange_to_tcp_m
        on_axis = True
        for i in reversed(range(NUM_ARM_JOINTS)):
            z = z + self._d[i]
            if on_axis:
                xr, yr = 0.0, 0.0
            else:
                xr = cos[i] * x - sin[i] * y
                yr = sin[i] * x + cos[i] * y
            x = xr + self._a[i] if self._a[i] != 0.0 else xr
            y, z = (
                _lin(self._cos_alpha[i], yr, -self._sin_alpha[i], z),
                _lin(self._sin_alpha[i], yr, self._cos_alpha[i], z),
            )
            on_axis = False
        out = np.empty((*batch, 3), dtype=self.dtype)
        out[..., 0], out[..., 1], out[..., 2] = x, y, z
        return out

    def _joint_frames(self, q: FloatArray) -> FloatArray:
        """Poses (..., 6, 4, 4) of the DH frames 1..6 (each joint's own frame) in the base frame."""
        batch = q.shape[:-1]
        theta = q + self._offsets.astype(q.dtype)
        ct, st = _cos_sin(theta)
        ca = np.array(self._cos_alpha, dtype=q.dtype)
        sa = np.array(self._sin_alpha, dtype=q.dtype)
        d = np.array(self._d, dtype=q.dtype)
        links = np.zeros((*batch, NUM_ARM_JOINTS, 4, 4), dtype=q.dtype)
        links[..., 0, 0], links[..., 0, 1], links[..., 0, 3] = ct, -st, np.array(self._a, dtype=q.dtype)
        links[..., 1, 0], links[..., 1, 1], links[..., 1, 2], links[..., 1, 3] = (
            st * ca,
            ct * ca,
            -sa,
            -sa * d,
        )
        links[..., 2, 0], links[..., 2, 1], links[..., 2, 2], links[..., 2, 3] = st * sa, ct * sa, ca, ca * d
        links[..., 3, 3] = 1.0
        frames = np.empty_like(links)
        frames[..., 0, :, :] = links[..., 0, :, :]
        for i in range(1, NUM_ARM_JOINTS):
            np.matmul(frames[..., i - 1, :, :], links[..., i, :, :], out=frames[..., i, :, :])
        return frames

    def _build_torch_chain(self) -> Any:
        import pytorch_kinematics as pk
        import torch

        chain = pk.build_serial_chain_from_urdf(PIPER_URDF_PATH.read_text(), TCP_LINK)
        return chain.to(dtype=torch.float64 if self.dtype == np.float64 else torch.float32)

    def _poses_torch(self, q: FloatArray) -> FloatArray:
        import torch

        batch = q.shape[:-1]
        th = torch.from_numpy(np.ascontiguousarray(q.reshape(-1, NUM_ARM_JOINTS), dtype=self.dtype))
        with torch.inference_mode():
            matrices = self._chain.forward_kinematics(th).get_matrix()
        return np.asarray(matrices.numpy()).reshape(*batch, 4, 4)

    # -- inverse kinematics ----------------------------------------------------------------------------------

    def inverse_position(
        self,
        target_position_m: FloatArray,
        seed_joint_positions_rad: FloatArray,
        target_orientation: FloatArray | None = None,
    ) -> tuple[FloatArray, bool, float]:
        """Solve for joints (6,) that put the TCP at `target_position_m` (3,), within the joint limits.

        Args:
            target_position_m: (3,) target in the base frame, m.
            seed_joint_positions_rad: (6,) where to start (the arm's current joints): of several solutions the
                one nearest the seed is returned.
            target_orientation: optional (3,) desired direction of the tool axis (the flange z axis, pointing
                from the wrist to the fingertips), e.g. (0, 0, -1) for a top-down grasp; need not be unit.

        Returns:
            (joints_rad, reached, error_m): `reached` is False when no in-limit solution lands within
            `ik_tolerance_m` (and `ik_axis_tolerance_rad` if an axis was asked); do not send those joints.
        """
        axis = None if target_orientation is None else np.asarray(target_orientation, dtype=float)[None]
        result = self.inverse_positions(
            np.asarray(target_position_m, dtype=float)[None], seed_joint_positions_rad, axis
        )
        return result.joints_rad[0], bool(result.reached[0]), float(result.error_m[0])

    def inverse_positions(
        self,
        target_positions_m: FloatArray,
        seed_joint_positions_rad: FloatArray,
        target_orientations: FloatArray | None = None,
    ) -> IKResult:
        """Solve many targets at once: `inverse_position` for (N, 3) targets, one seed (6,) or (N, 6) seeds.

        Args:
            target_positions_m: (N, 3) targets in the base frame, m.
            seed_joint_positions_rad: (6,) or (N, 6) starting joints.
            target_orientations: None, or (3,) or (N, 3) desired tool-axis directions.
        """
        targets = np.asarray(target_positions_m, dtype=float)
        if targets.ndim != 2 or targets.shape[1] != 3:
            raise ValueError(f"target positions must have shape (N, 3), got {targets.shape}")
        n = targets.shape[0]
        seeds = np.broadcast_to(np.asarray(seed_joint_positions_rad, dtype=float), (n, NUM_ARM_JOINTS))
        if not np.all(np.isfinite(targets)) or not np.all(np.isfinite(seeds)):
            raise ValueError("IK targets and seeds must be finite (got NaN or inf)")
        axes = None
        if target_orientations is not None:
            axes = np.broadcast_to(np.asarray(target_orientations, dtype=float), (n, 3))
            norms = np.linalg.norm(axes, axis=1, keepdims=True)
            if np.any(norms < 1e-9):
                raise ValueError("a target tool-axis direction must be a non-zero vector")
            axes = axes / norms
        lower, upper = self.joint_limits_rad[:, 0], self.joint_limits_rad[:, 1]
        seeds = np.clip(seeds, lower, upper)

        q, err, ang = self._solve(targets, seeds, axes)
        reached = self._reached(err, ang)
        missing = np.flatnonzero(~reached)
        if missing.size and self.ik_restarts > 0:
            rng = np.random.default_rng(self.seed)
            k = self.ik_restarts
            near = seeds[missing, None, :] + rng.normal(0.0, self.ik_restart_spread_rad, (missing.size, k, 6))
            # The other starts: of a pool of random in-limit configurations, those whose TCP is nearest the target
            # (FK of the pool costs microseconds and finds the far branches, e.g. reaching over the shoulder).
            pool = rng.uniform(lower, upper, (missing.size, _RESTART_POOL, 6))
            pool_distance = np.linalg.norm(self._positions_numpy(pool) - targets[missing, None], axis=2)
            nearest = np.argsort(pool_distance, axis=1)[:, :k]
            sampled = np.take_along_axis(pool, nearest[:, :, None], axis=1)
            starts = np.where((np.arange(k) < (k + 1) // 2)[None, :, None], near, sampled)
            starts = np.clip(starts, lower, upper).reshape(-1, NUM_ARM_JOINTS)
            rep_axes = None if axes is None else np.repeat(axes[missing], k, axis=0)
            q_r, err_r, ang_r = self._solve(np.repeat(targets[missing], k, axis=0), starts, rep_axes)
            # Candidates per missing target: the seed's own solution first, then the restarts.
            cand_q = np.concatenate([q[missing, None], q_r.reshape(-1, k, 6)], axis=1)
            cand_err = np.concatenate([err[missing, None], err_r.reshape(-1, k)], axis=1)
            cand_ang = np.concatenate([ang[missing, None], ang_r.reshape(-1, k)], axis=1)
            ok = self._reached(cand_err, cand_ang)
            distance = np.linalg.norm(cand_q - seeds[missing, None], axis=2)
            # Reached candidates rank by closeness to the seed; the others after them, by their miss.
            score = np.where(ok, distance, 1e6 + cand_err + self.ik_axis_weight_m * cand_ang)
            best = np.argmin(score, axis=1)
            rows = np.arange(missing.size)
            q[missing], err[missing], ang[missing] = (
                cand_q[rows, best],
                cand_err[rows, best],
                cand_ang[rows, best],
            )
            reached[missing] = ok[rows, best]
        return IKResult(joints_rad=q, reached=reached, error_m=err, axis_error_rad=ang)

    def _reached(self, err: FloatArray, ang: FloatArray) -> np.ndarray:
        return (err <= self.ik_tolerance_m) & (ang <= self.ik_axis_tolerance_rad)

    def _residual(
        self, q: FloatArray, targets: FloatArray, axes: FloatArray | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Residual (B, 3 or 6), Jacobian (B, 3 or 6, 6) and tool axis (B, 3) at joints q (B, 6)."""
        frames = self._joint_frames(q)
        z = frames[:, :, :3, 2]
        origins = frames[:, :, :3, 3]
        tool_axis = z[:, -1]
        tcp = origins[:, -1] + self.flange_to_tcp_m * tool_axis
        # Revolute joint i moves the TCP at z_i x (p - o_i) and turns the tool axis at z_i x t.
        jac = np.cross(z, tcp[:, None, :] - origins).transpose(0, 2, 1)
        residual = targets - tcp
        if axes is not None:
            w = self.ik_axis_weight_m
            jac_axis = w * np.cross(z, tool_axis[:, None, :]).transpose(0, 2, 1)
            jac = np.concatenate([jac, jac_axis], axis=1)
            residual = np.concatenate([residual, w * (axes - tool_axis)], axis=1)
        return residual, jac, tool_axis

    def _solve(
        self, targets: FloatArray, starts: FloatArray, axes: FloatArray | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Projected Levenberg-Marquardt from each start: joints (B, 6), position error (B,), axis error (B,)."""
        lower, upper = self.joint_limits_rad[:, 0], self.joint_limits_rad[:, 1]
        q = starts.copy()
        residual, jac, _ = self._residual(q, targets, axes)
        cost = np.einsum("bi,bi->b", residual, residual)
        damping = np.full(q.shape[0], 1e-2)
        # Converged well inside the tolerance, so that a reached answer is not borderline.
        converged_cost = (self.ik_tolerance_m / 20) ** 2
        active = cost > converged_cost
        eye = np.eye(residual.shape[1])
        for _ in range(self.ik_max_iterations):
            if not active.any():
                break
            idx = np.flatnonzero(active)
            j, r, qa = jac[idx], residual[idx], q[idx]
            lam2 = (damping[idx] ** 2)[:, None, None]
            step = self._dls_step(j, r, lam2, eye)
            # A joint at a limit that the step pushes further out is frozen and the step re-solved without it.
            blocked = ((qa <= lower + 1e-12) & (step < 0)) | ((qa >= upper - 1e-12) & (step > 0))
            if blocked.any():
                step = self._dls_step(j * ~blocked[:, None, :], r, lam2, eye)
            trial = np.clip(qa + step, lower, upper)
            sub_axes = None if axes is None else axes[idx]
            t_residual, t_jac, _ = self._residual(trial, targets[idx], sub_axes)
            t_cost = np.einsum("bi,bi->b", t_residual, t_residual)
            better = t_cost < cost[idx]
            # A start that creeps (accepted steps gaining under a micrometre) sits in a local minimum.
            creeping = better & (np.sqrt(cost[idx]) - np.sqrt(t_cost) < 1e-6)
            acc = idx[better]
            q[acc], residual[acc], jac[acc], cost[acc] = (
                trial[better],
                t_residual[better],
                t_jac[better],
                t_cost[better],
            )
            damping[acc] = np.maximum(damping[acc] * 0.3, 1e-5)
            rej = idx[~better]
            damping[rej] *= 4.0
            moved = np.abs(trial - qa).max(axis=1) > 1e-9
            # Stop a start once it converged, cannot move any more, or the damping says no step helps.
            active[idx] = (cost[idx] > converged_cost) & moved & ~creeping & (damping[idx] < 1e3)
        residual, _, tool_axis = self._residual(q, targets, axes)
        err = np.linalg.norm(residual[:, :3], axis=1)
        if axes is None:
            ang = np.zeros(q.shape[0])
        else:
            ang = np.arccos(np.clip(np.einsum("bi,bi->b", tool_axis, axes), -1.0, 1.0))
        return q, err, ang

    @staticmethod
    def _dls_step(jac: FloatArray, residual: FloatArray, lam2: FloatArray, eye: FloatArray) -> FloatArray:
        """Damped least squares: J^T (J J^T + lambda^2 I)^-1 r, batched."""
        jjt = jac @ jac.transpose(0, 2, 1) + lam2 * eye
        return np.einsum("bij,bi->bj", jac, np.linalg.solve(jjt, residual[:, :, None])[:, :, 0])
