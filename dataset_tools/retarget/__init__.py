"""Retargeting: foot and body targets -> robot joint angles.

``leg_ik`` is the analytic planar-leg IK (foot target relative to the hip -> HFE, KFE); the
keyframe source uses it, and the motion-capture retargeting builds on it.
"""

from dataset_tools.retarget.leg_ik import IKResult, LegIK, PlanarLeg

__all__ = ["IKResult", "LegIK", "PlanarLeg"]
