"""The lab: the MuJoCo world served as a real robot would be (`mars lab serve`), over CRI."""

from mars_skills.lab.controller import ArmController, ControllerOptions
from mars_skills.lab.cri_server import DEFAULT_LAB_PORT, CRIControllerSim
from mars_skills.lab.errors import LabError
from mars_skills.lab.faults import FAULT_KINDS, Fault, FaultKind, as_faults, parse_fault
from mars_skills.lab.ik import IKResult, IKStatus, solve_flange_pose
from mars_skills.lab.trajectory import JointPath, Trapezoid, plan_joint_move, plan_linear_move

__all__ = [
    "DEFAULT_LAB_PORT",
    "FAULT_KINDS",
    "ArmController",
    "CRIControllerSim",
    "ControllerOptions",
    "Fault",
    "FaultKind",
    "IKResult",
    "IKStatus",
    "JointPath",
    "LabError",
    "Trapezoid",
    "as_faults",
    "parse_fault",
    "plan_joint_move",
    "plan_linear_move",
    "solve_flange_pose",
]
