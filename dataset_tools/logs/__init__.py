"""Robot logs -> clips: ROS 2 bags, CSV and NPZ logs, a live UDP stream (record/replay).

Stages (data flows one way): a source reader (``sources.read_log``) gives a ``JointLog`` in the
log's own names and units; ``mapping`` turns it into the robot's joints in rad; ``processing``
cleans, splits, resamples and cuts it into clip pieces; ``log_to_clips`` validates and writes clips.
"""


def __getattr__(name: str):
    # JointLog on first use (PEP 562): the package's light modules (processing_config) load without numpy.
    if name == "JointLog":
        from dataset_tools.logs.joint_log import JointLog

        return JointLog
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["JointLog"]
