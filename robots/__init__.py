"""Robot descriptions and their facts, shared by the dataset tools and the trainer.

    >>> import robots
    >>> solo = robots.load("solo8")
    >>> solo.joint_names[:2]
    ('FL_HFE', 'FL_KFE')
"""

from robots.spec import (
    ContactConfig,
    ControlConfig,
    JointLimits,
    RobotDescriptionError,
    RobotSpec,
    available,
    load,
)

__all__ = [
    "ContactConfig",
    "ControlConfig",
    "JointLimits",
    "RobotDescriptionError",
    "RobotSpec",
    "available",
    "load",
]
