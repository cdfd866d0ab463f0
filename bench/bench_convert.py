"""Log conversion throughput: a generated one-hour 500 Hz Solo8 raw log (1.8 M samples x 8 joints,
ROS 2 MCAP as ``smsl-dataset record`` writes it) through ``convert_log`` (read, map, sort/dedupe,
stale/gap checks, resample to 50 Hz, trim, validate, write the clip).

Prints `name: value unit (reference: value unit, ratio R)`, the reference measured in the same run:
- convert_throughput: source samples/s of the whole conversion (target >= 500,000 samples/s) vs
  reading and decoding the same log alone (``read_rosbag``), the floor any conversion pays.
- convert_throughput_imu (``--imu``): the same with an /imu orientation per sample.

    python bench/bench_convert.py [--seconds 3600] [--rate 500] [--repeat 3] [--imu]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from timing import best_of  # bench/timing.py

import robots
from dataset_tools.logs.log_to_clips import convert_log
from dataset_tools.logs.raw_mcap import write_raw_log
from dataset_tools.logs.rosbag import read_rosbag


def generated_log(path: Path, seconds: float, rate: float, imu: bool = False) -> int:
    """A hand-moved-looking log: slow sinusoids around the standing pose, 500 Hz, epoch stamps;
    with ``imu`` also an /imu orientation per sample (what the master-board bridge streams)."""
    from dataset_tools.rotations import quat_from_rpy

    spec = robots.load("solo8")
    n = int(seconds * rate)
    t = np.arange(n) / rate
    phase = 2 * np.pi * 0.4 * t[:, None] + np.arange(8)
    q = spec.default_pose + 0.3 * np.sin(phase) + 0.05 * np.sin(7.3 * phase)
    t_ns = 1_700_000_000 * 10**9 + np.round(t * 1e9).astype(np.int64)
    quat = quat_from_rpy(np.stack([0.1 * np.sin(t), 0.05 * np.cos(t), 0.01 * t], axis=1)) if imu else None
    write_raw_log(path, t_ns, spec.joint_names, q, quat_xyzw=quat)
    return n


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=3600.0, help="log length (default one hour)")
    p.add_argument("--rate", type=float, default=500.0, help="log sample rate, Hz")
    p.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    p.add_argument("--imu", action="store_true", help="the log also carries /imu (one orientation per sample)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_convert_") as tmp:
        raw = Path(tmp) / "raw.mcap"
        n = generated_log(raw, args.seconds, args.rate, args.imu)
        t_read, log = best_of(lambda: read_rosbag(raw), args.repeat)
        assert log.num_samples == n
        t_conv, result = best_of(lambda: convert_log(raw, Path(tmp) / "clip.mcap"), args.repeat)
        assert result.log_samples == n and len(result.written) == 1
    conv, ref = n / t_conv, n / t_read
    name = "convert_throughput_imu" if args.imu else "convert_throughput"
    print(f"{name}: {conv:,.0f} samples/s (reference: read/decode alone {ref:,.0f} samples/s, ratio {conv / ref:.2f})")


if __name__ == "__main__":
    main()
