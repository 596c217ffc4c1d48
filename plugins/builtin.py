"""Registers afi-bt's built-in plugins through the `afi_bt` entry-point group, exactly as a third party would.

Each hook imports its modules lazily, so that listing plugins does not import torch or open3d.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from afi_bt import PluginSpec, hookimpl

if TYPE_CHECKING:
    from afi_bt.plugins.vla.afi_flow.configuration_afi_flow import AfiFlowPolicyConfig
    from afi_bt.plugins.vla.afi_flow.policy_afi_flow import AfiFlowPolicy


def _build_afi_flow(config: AfiFlowPolicyConfig) -> AfiFlowPolicy:
    # torch is imported only when a tree actually builds the policy.
    from afi_bt.plugins.vla.afi_flow.policy_afi_flow import AfiFlowPolicy

    return AfiFlowPolicy(config)


@hookimpl
def afi_vla_backbones() -> list[PluginSpec]:
    from afi_bt.plugins.vla.afi_flow.configuration_afi_flow import AfiFlowPolicyConfig

    return [
        PluginSpec(
            "afi_flow",
            _build_afi_flow,
            AfiFlowPolicyConfig,
            "Small pi0-style flow-matching policy (front + wrist cameras, proprioception, instruction), "
            "trained on the simulator's expert demonstrations; ships with a checkpoint.",
        )
    ]


@hookimpl
def afi_task_decomposers() -> list[PluginSpec]:
    from afi_bt.plugins.decomposers.rule_based import RuleBasedDecomposer, RuleBasedDecomposerConfig

    return [
        PluginSpec(
            "rule_based",
            RuleBasedDecomposer,
            RuleBasedDecomposerConfig,
            "Pick X -> place/stack/insert into Y from the instruction's wording; 'Avoid Z.' adds avoid phrases.",
        )
    ]


@hookimpl
def afi_kinematics_models() -> list[PluginSpec]:
    from afi_bt.plugins.kinematics.piper import PiperKinematicsConfig, build_piper_kinematics

    return [
        PluginSpec(
            "piper",
            build_piper_kinematics,
            PiperKinematicsConfig,
            "AgileX Piper: batched closed-form modified-DH FK of the tool-centre point (or pytorch-kinematics "
            "on the shipped URDF) and damped-least-squares IK within the joint limits.",
        )
    ]


@hookimpl
def afi_affordance_subfields() -> list[PluginSpec]:
    from afi_bt.plugins.subfields.avoid_region import AvoidRegion, AvoidRegionConfig
    from afi_bt.plugins.subfields.obstacle_avoidance import ObstacleAvoidance, ObstacleAvoidanceConfig
    from afi_bt.plugins.subfields.target_guidance import TargetGuidance, TargetGuidanceConfig

    return [
        PluginSpec(
            "target_guidance",
            TargetGuidance,
            TargetGuidanceConfig,
            "V_target: distance from the stage target's centroid, normalised to [0, 1] (higher = farther).",
        ),
        PluginSpec(
            "obstacle_avoidance",
            ObstacleAvoidance,
            ObstacleAvoidanceConfig,
            "V_obst: high on and near scene points, exempt around the EEF and within a buffer of the target.",
        ),
        PluginSpec(
            "avoid_region",
            AvoidRegion,
            AvoidRegionConfig,
            "V_avoid: repels from the objects the instruction says to avoid ('Avoid the black cup.').",
        ),
    ]


@hookimpl
def afi_perception_models() -> list[PluginSpec]:
    from afi_bt.plugins.perception.sim_segmentation import SimSegmentation, SimSegmentationConfig

    return [
        PluginSpec(
            "sim_segmentation",
            SimSegmentation,
            SimSegmentationConfig,
            "Ground-truth masks from a simulator's per-pixel object ids, matched to the phrase by label "
            "('the carrot', 'yellow pen' -> 'pen'); empty on frames without segmentation.",
        )
    ]
