"""robots: embodiments as config (TOML + MJCF), IK, time parameterization and kinematic
validation of SkillPlans in MuJoCo.

>>> import robots
>>> robot = robots.load("kinova_gen3_7dof")
>>> report = robots.validate(robot, plan)      # plan: a skills.SkillPlan
"""
from .config import CameraConfig, JointLimits, RobotConfig, UtensilSpeed, load_config
from .errors import ModelFileError, RobotConfigError, RobotError, TrajectoryError, UnknownRobotError
from .robot import ConfigFailure, Robot, available, load, load_available
from .timing import JointTrajectory, parameterize
from .transforms import Transform
from .validate import ValidationReport, Validator, Violation, validate

__all__ = [
    "CameraConfig", "ConfigFailure", "JointLimits", "JointTrajectory", "ModelFileError", "Robot", "RobotConfig", "RobotConfigError",
    "RobotError", "Transform", "TrajectoryError", "UnknownRobotError", "UtensilSpeed", "ValidationReport", "Validator", "Violation",
    "available", "load", "load_available", "load_config", "parameterize", "validate",
]
