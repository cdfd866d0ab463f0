"""The runtime's log: one MCAP in the raw-log layout (``dataset_tools.logs.raw_mcap``), so that
``smsl-dataset convert`` turns a robot's own run into clips, plus one JSON record per cycle.

  /joint_states  sensor_msgs/JointState  every sensor line the cycle used (robot joint order,
                                         position and velocity), stamped with the robot's clock
  /imu           sensor_msgs/Imu         its orientation
  /deploy/cycle  JSON                    cycle, t (s, runtime clock), mode, reason, sensor_seq,
                                         sensor_age_ms, observation, action_raw, action, target,
                                         rate_limited, command {skill, velocity}, timing_ms
                                         {observation, policy, send, cycle}, pitch, roll
"""

from __future__ import annotations

from pathlib import Path

from dataset_tools.logs.raw_mcap import RawLogWriter

TOPIC_CYCLE = "/deploy/cycle"


class RunLog:
    def __init__(self, path: str | Path, source: str, joint_names):
        self.writer = RawLogWriter(path, source=source)
        self.names = list(joint_names)
        self._last_seq: int | None = None

    def sensors(self, seq: int, t_ns: int, position, velocity, quat_xyzw, log_time_ns: int) -> None:
        """A sensor line, once (a cycle that reuses the last line does not write it again)."""
        if seq == self._last_seq:
            return
        self._last_seq = seq
        self.writer.add(t_ns, self.names, [float(x) for x in position], quat_xyzw=[float(x) for x in quat_xyzw],
                        velocity=[float(x) for x in velocity], log_time_ns=log_time_ns)

    def cycle(self, log_time_ns: int, record: dict) -> None:
        self.writer.add_json(TOPIC_CYCLE, log_time_ns, record)

    def close(self) -> None:
        self.writer.close()
