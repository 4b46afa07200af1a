"""skills: food/plate types, the SkillPlan trajectory type and the feeding skills.

Pure geometry on numpy: this package imports no simulator, robot or device.
"""
from .acquisition import Scoop, Skewer, Twirl
from .base import Skill, SkillKind
from .errors import ParameterError, PlanFormatError, SkillError, UnknownSkillError
from .food import ENVIRONMENTS, FOOD_CLASSES, UNKNOWN_FOOD, FoodItem, Plate
from .plan import PLAN_SCHEMA_VERSION, Phase, PlanSample, SkillPlan
from .post_acquisition import Dip
from .pre_acquisition import Cut, Flip, Push, PushNegX, PushNegY, PushPosX, PushPosY
from .registry import ACQUISITION, POST_ACQUISITION, PRE_ACQUISITION, available, get

__all__ = [
    "ACQUISITION", "POST_ACQUISITION", "PRE_ACQUISITION", "Cut", "Dip", "Flip", "Push", "PushNegX", "PushNegY", "PushPosX", "PushPosY",
    "Scoop", "Skewer", "Skill", "SkillKind", "Twirl", "available", "get",
    "ENVIRONMENTS",
    "FOOD_CLASSES",
    "UNKNOWN_FOOD",
    "FoodItem",
    "ParameterError",
    "Phase",
    "PlanFormatError",
    "PlanSample",
    "PLAN_SCHEMA_VERSION",
    "Plate",
    "SkillError",
    "SkillPlan",
    "UnknownSkillError",
]
