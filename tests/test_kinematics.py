"""Piper kinematics: the URDF written from the DH table, FK against the DH reference, IK, and the plugin."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from afi_bt.interfaces import KinematicsModel
from afi_bt.kinematics import piper_description as pd
from afi_bt.kinematics.piper_kinematics import PiperKinematics
from afi_bt.kinematics.urdf import (
    PIPER_URDF_PATH,
    dh_joint_origin,
    matrix_from_rpy,
    piper_urdf,
    rot_z,
    rpy_from_matrix,
)
from afi_bt.params import ParameterError
from afi_bt.registry import PluginRegistry

LOWER, UPPER = pd.PIPER_JOINT_LIMITS_RAD[:, 0], pd.PIPER_JOINT_LIMITS_RAD[:, 1]


def random_joints(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(LOWER, UPPER, (n, 6))


@pytest.fixture(scope="module")
def kin() -> PiperKinematics:
    return PiperKinematics()


@pytest.fixture(scope="module")
def torch_kin() -> PiperKinematics:
    return PiperKinematics(backend="torch", dtype="float64")


# -- URDF ------------------------------------------------------------------------------------------------------


def test_rpy_round_trip_including_gimbal_lock() -> None:
    for rpy in [
        (0.3, -0.4, 2.0),
        (math.pi / 2, -0.1358, -math.pi),
        (0.2, math.pi / 2, 0.0),
        (0.0, -math.pi / 2, 0.7),
    ]:
        rotation = matrix_from_rpy(*rpy)
        np.testing.assert_allclose(matrix_from_rpy(*rpy_from_matrix(rotation)), rotation, atol=1e-12)


def test_joint_origin_times_joint_rotation_is_the_dh_link_transform() -> None:
    for link in pd.PIPER_DH:
        xyz, rotation = dh_joint_origin(link)
        origin = np.eye(4)
        # Through rpy, as the URDF stores it.
        origin[:3, :3] = matrix_from_rpy(*rpy_from_matrix(rotation))
        origin[:3, 3] = xyz
        for q in (-1.1, 0.0, 0.4, 2.5):
            joint = np.eye(4)
            joint[:3, :3] = rot_z(q)
            np.testing.assert_allclose(origin @ joint, pd.dh_link_transform(link, q), atol=1e-12)


def test_joint_origin_of_row_4_by_hand() -> None:
    # a = -21.98 mm, alpha = +90 deg, d = 250.75 mm: TransX(a) then d along RotX(90) z = -y.
    xyz, rotation = dh_joint_origin(pd.PIPER_DH[3])
    np.testing.assert_allclose(xyz, [-0.02198, -0.25075, 0.0], atol=1e-12)
    np.testing.assert_allclose(rotation, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_shipped_urdf_is_the_generators_output() -> None:
    assert PIPER_URDF_PATH.read_text() == piper_urdf(), (
        "afi_bt/kinematics/piper.urdf is stale: run `python -m afi_bt.kinematics.urdf > afi_bt/kinematics/piper.urdf`"
    )


def test_urdf_joints_limits_and_fingers() -> None:
    root = ET.fromstring(piper_urdf())
    joints = {j.get("name"): j for j in root.iter("joint")}
    for i in range(6):
        joint = joints[f"joint{i + 1}"]
        assert joint.get("type") == "revolute"
        limit = joint.find("limit")
        assert limit is not None
        assert float(limit.get("lower", "nan")) == pd.PIPER_JOINT_LIMITS_RAD[i, 0]
        assert float(limit.get("upper", "nan")) == pd.PIPER_JOINT_LIMITS_RAD[i, 1]
        assert float(limit.get("velocity", "0")) > 0 and float(limit.get("effort", "0")) > 0
    for name in ("finger_left_joint", "finger_right_joint"):
        limit = joints[name].find("limit")
        assert joints[name].get("type") == "prismatic" and limit is not None
        assert (float(limit.get("lower", "nan")), float(limit.get("upper", "nan"))) == (0.0, 0.035)
    assert joints["finger_right_joint"].find("mimic") is not None
    for link in root.iter("link"):
        if link.get("name") != "tcp":
            assert link.find("collision/geometry") is not None, (
                f"link {link.get('name')} has no collision shape"
            )
    assert "tcp" in {link.get("name") for link in root.iter("link")}
    assert "tcp" not in {link.get("name") for link in ET.fromstring(piper_urdf(tcp=False)).iter("link")}


# -- forward kinematics ----------------------------------------------------------------------------------------


def test_urdf_flange_at_zero_joints_is_the_dh_check_value() -> None:
    import pytorch_kinematics as pk
    import torch

    chain = pk.build_serial_chain_from_urdf(PIPER_URDF_PATH.read_text(), "link6").to(dtype=torch.float64)
    pose = chain.forward_kinematics(torch.zeros(1, 6, dtype=torch.float64)).get_matrix()[0].numpy()
    # Check value: x=56.128 mm, y=0, z=213.266 mm, rx=0, ry=85 deg, rz=0 (given to 1 um).
    np.testing.assert_allclose(pose[:3, 3], [0.056128, 0.0, 0.213266], atol=1e-6)
    np.testing.assert_allclose(np.degrees(rpy_from_matrix(pose[:3, :3])), [0.0, 85.0, 0.0], atol=1e-3)
    lower, upper = chain.get_joint_limits()
    np.testing.assert_array_equal(np.stack([lower, upper], axis=1), pd.PIPER_JOINT_LIMITS_RAD)


def test_mujoco_reads_the_urdf_with_the_same_kinematics() -> None:
    # A second, independent URDF parser: MuJoCo's own importer must place link6 where the DH chain does.
    import mujoco

    model = mujoco.MjModel.from_xml_string(piper_urdf())
    data = mujoco.MjData(model)
    flange = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "link6")
    for q in random_joints(5, seed=7):
        data.qpos[:6] = q
        mujoco.mj_kinematics(model, data)
        expected = pd.dh_flange_pose(q)
        np.testing.assert_allclose(data.xpos[flange], expected[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.xmat[flange].reshape(3, 3), expected[:3, :3], atol=1e-9)


def test_tcp_link_is_offset_along_the_flange_axis(torch_kin: PiperKinematics) -> None:
    q = random_joints(5, seed=3)
    flange = np.stack([pd.dh_flange_pose(x) for x in q])
    tcp = torch_kin.forward_poses(q)
    np.testing.assert_allclose(tcp[:, :3, :3], flange[:, :3, :3], atol=1e-6)
    np.testing.assert_allclose(
        np.linalg.norm(tcp[:, :3, 3] - flange[:, :3, 3], axis=1), pd.FLANGE_TO_TCP_M, atol=1e-6
    )


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_fk_matches_the_independent_dh_chain(
    backend: str, kin: PiperKinematics, torch_kin: PiperKinematics
) -> None:
    model = kin if backend == "numpy" else torch_kin
    q = random_joints(50, seed=0)
    expected_tcp = np.stack([pd.dh_tcp_position(x) for x in q])
    expected_flange = np.stack([pd.dh_flange_pose(x) for x in q])
    tol = 1e-12 if backend == "numpy" else 1e-6  # pytorch-kinematics parses URDF angles in float32
    np.testing.assert_allclose(model.forward_positions(q), expected_tcp, atol=tol)
    poses = model.forward_poses(q)
    np.testing.assert_allclose(poses[:, :3, 3], expected_tcp, atol=tol)
    np.testing.assert_allclose(poses[:, :3, :3], expected_flange[:, :3, :3], atol=max(tol, 1e-6))


def test_backends_agree_and_float32_is_close(kin: PiperKinematics, torch_kin: PiperKinematics) -> None:
    q = random_joints(1000, seed=1)
    reference = kin.forward_positions(q)
    assert np.abs(torch_kin.forward_positions(q) - reference).max() < 1e-6
    lean = PiperKinematics(dtype="float32").forward_positions(q.astype(np.float32))
    assert lean.dtype == np.float32
    assert np.abs(lean - reference).max() < 1e-5


def test_fk_is_batched_over_any_leading_shape(kin: PiperKinematics) -> None:
    q = random_joints(24, seed=2).reshape(2, 3, 4, 6)
    flat = kin.forward_positions(q.reshape(-1, 6))
    assert kin.forward_positions(q).shape == (2, 3, 4, 3)
    np.testing.assert_allclose(kin.forward_positions(q).reshape(-1, 3), flat)
    assert kin.forward_poses(q).shape == (2, 3, 4, 4, 4)
    assert kin.forward_positions(q[0, 0, 0]).shape == (3,)
    with pytest.raises(ValueError, match=r"\(\.\.\., 6\)"):
        kin.forward_positions(np.zeros((4, 7)))


def test_joint6_does_not_move_the_tcp_but_turns_the_pose(kin: PiperKinematics) -> None:
    q = np.array([0.3, 1.0, -1.0, 0.2, 0.5, 0.0])
    turned = q + np.array([0, 0, 0, 0, 0, 1.0])
    np.testing.assert_allclose(kin.forward_positions(turned), kin.forward_positions(q), atol=1e-12)
    assert not np.allclose(kin.forward_poses(turned)[:3, 0], kin.forward_poses(q)[:3, 0])


# -- inverse kinematics ----------------------------------------------------------------------------------------


def test_ik_round_trip_from_the_home_pose(kin: PiperKinematics) -> None:
    q = random_joints(20, seed=4)
    targets = kin.forward_positions(q)
    result = kin.inverse_positions(targets, pd.PIPER_HOME_RAD)
    assert result.reached.all()
    errors = np.linalg.norm(kin.forward_positions(result.joints_rad) - targets, axis=1)
    assert errors.max() < kin.ik_tolerance_m
    np.testing.assert_allclose(errors, result.error_m, atol=1e-9)


def test_ik_finds_the_over_the_shoulder_branch(kin: PiperKinematics) -> None:
    # Behind the base and high: from the home pose the solver runs into J1's limit; only restarts from
    # configurations already reaching backwards (J2 near 0, J3 near its lower limit) get there.
    for q in ([0.32, 0.341, -2.853, -1.677, 0.194, 1.064], [-0.298, 0.109, -2.87, -0.925, 0.528, 1.829]):
        target = kin.forward_positions(np.array(q))
        assert target[0] < -0.6
        joints, reached, error_m = kin.inverse_position(target, pd.PIPER_HOME_RAD)
        assert reached and error_m < kin.ik_tolerance_m


def test_single_target_ik_matches_the_protocol(kin: PiperKinematics) -> None:
    assert isinstance(kin, KinematicsModel)
    target = kin.forward_positions(np.array([0.4, 1.5, -1.2, 0.3, -0.5, 0.0]))
    joints, reached, error_m = kin.inverse_position(target, pd.PIPER_HOME_RAD)
    assert reached and joints.shape == (6,) and error_m < kin.ik_tolerance_m
    assert np.linalg.norm(kin.forward_positions(joints) - target) == pytest.approx(error_m, abs=1e-9)


def test_ik_stays_near_the_seed_for_a_nearby_target(kin: PiperKinematics) -> None:
    seed = pd.PIPER_HOME_RAD
    delta = np.array([0.05, -0.04, 0.03, 0.05, -0.05, 0.0])
    target = kin.forward_positions(seed + delta)
    joints, reached, _ = kin.inverse_position(target, seed)
    assert reached
    assert np.linalg.norm(joints - seed) <= np.linalg.norm(delta) + 1e-3


def test_ik_of_an_unreachable_point_reports_failure(kin: PiperKinematics) -> None:
    joints, reached, error_m = kin.inverse_position(np.array([2.0, 0.0, 0.2]), pd.PIPER_HOME_RAD)
    assert not reached
    # The arm reaches about 0.7 m: the best it can do is stretched out towards the point, still >1.2 m off.
    assert 1.2 < error_m < 1.5
    assert np.all((joints >= LOWER) & (joints <= UPPER))


def test_ik_never_returns_out_of_limit_joints(kin: PiperKinematics) -> None:
    rng = np.random.default_rng(5)
    targets = np.concatenate(
        [kin.forward_positions(random_joints(8, seed=6)), rng.uniform(-1.5, 1.5, (8, 3))]
    )
    # Seeds far outside the limits are clamped before solving, not trusted.
    seed = np.array([3.0, -1.0, 1.0, 2.5, -2.0, 3.0])
    result = kin.inverse_positions(targets, seed)
    assert np.all((result.joints_rad >= LOWER) & (result.joints_rad <= UPPER))
    assert result.reached[:8].all()
    far = np.linalg.norm(targets[8:] - np.array([0, 0, pd.PIPER_DH[0].d_m]), axis=1) > 0.9
    assert not result.reached[8:][far].any()


def test_ik_with_a_tool_axis_pointing_down(kin: PiperKinematics) -> None:
    down = np.array([0.0, 0.0, -1.0])
    targets = np.array([[0.3, 0.0, 0.05], [0.25, 0.1, 0.02]])
    result = kin.inverse_positions(targets, pd.PIPER_HOME_RAD, down)
    assert result.reached.all()
    poses = kin.forward_poses(result.joints_rad)
    assert np.all(poses[:, :3, 2] @ down > math.cos(kin.ik_axis_tolerance_rad))
    # 0.3 m up, pointing straight down would put the wrist 0.54 m high; J5 (+-70 deg) cannot bend that far.
    _, reached_down, _ = kin.inverse_position(np.array([0.3, 0.0, 0.3]), pd.PIPER_HOME_RAD, down)
    _, reached_any, _ = kin.inverse_position(np.array([0.3, 0.0, 0.3]), pd.PIPER_HOME_RAD)
    assert reached_any and not reached_down


def test_ik_rejects_nan_and_bad_shapes(kin: PiperKinematics) -> None:
    with pytest.raises(ValueError, match="finite"):
        kin.inverse_position(np.array([np.nan, 0.0, 0.2]), pd.PIPER_HOME_RAD)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        kin.inverse_positions(np.zeros((3, 2)), pd.PIPER_HOME_RAD)


# -- plugin ----------------------------------------------------------------------------------------------------


def test_piper_is_a_registered_kinematics_plugin() -> None:
    registry = PluginRegistry()
    assert "piper" in registry.names("kinematics")
    model = registry.create("kinematics", "piper", {"ik_tolerance_m": "0.002"})
    assert isinstance(model, KinematicsModel) and model.ik_tolerance_m == 0.002
    np.testing.assert_allclose(model.joint_limits_rad, pd.PIPER_JOINT_LIMITS_RAD)
    docs = {p.name: p.doc for p in registry.get("kinematics", "piper").params()}
    assert all(docs.values()), f"undocumented parameters: {[k for k, v in docs.items() if not v]}"
    with pytest.raises(ParameterError, match="ik_tolerance_m"):
        registry.create("kinematics", "piper", {"ik_tolerance_m": -1.0})
    with pytest.raises(ParameterError, match="numpy"):
        registry.create("kinematics", "piper", {"backend": "jax"})
