"""Robot logs -> clips: ROS 2 bags, CSV and NPZ logs, a live UDP stream (record/replay).

Stages (data flows one way): a source reader (``sources.read_log``) gives a ``JointLog`` in the
log's own names and units; ``mapping`` turns it into the robot's joints in rad; ``processing``
cleans, splits, resamples and cuts it into clip pieces; ``log_to_clips`` validates and writes clips.
"""

from dataset_tools.logs.joint_log import JointLog

__all__ = ["JointLog"]
