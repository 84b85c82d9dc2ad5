"""Model-based arm controllers: the arm model, differential IK, pose MPC and OSC."""

from mars_skills.control.arm_model import ArmModel
from mars_skills.control.ik import ArmIK, IKConfig, IKResult, IKStatus
from mars_skills.control.mpc import MPCConfig, MPCResult, MPCSolver, MPCStatus, PoseMPC
from mars_skills.control.osc import OSCGains, OSCResult, OSCStatus, osc_torques, pose_error

__all__ = [
    "ArmIK",
    "ArmModel",
    "IKConfig",
    "IKResult",
    "IKStatus",
    "MPCConfig",
    "MPCResult",
    "MPCSolver",
    "MPCStatus",
    "OSCGains",
    "OSCResult",
    "OSCStatus",
    "PoseMPC",
    "osc_torques",
    "pose_error",
]
