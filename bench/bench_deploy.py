"""Deploy runtime timing: the compute time of one 50 Hz cycle (read the socket, build the
observation, ONNX Runtime, safety, send the control line) against the 20 ms budget, and the
loop's period jitter (99th percentile of |period - 20 ms|).

Measured: ``smsl_train.deploy.runtime.Runtime`` on the real clock driving ``smsl-train sim-robot``
(a separate process, real time, 200 sensor lines/s on 127.0.0.1) for ``--cycles`` cycles, with
the CPU preset's actor exported to ONNX (an MLP [128, 128, 128] on 35 inputs, untrained weights:
the cost does not depend on them). The compute time's reference is the 20 ms budget (ratio =
median compute / budget; below 1 leaves the rest of the period idle); the jitter's reference is
the period itself. Logging to MCAP is off (``--log`` turns it on).
Prints `name: value unit (reference: value unit, ratio R)`.

    python bench/bench_deploy.py [--cycles 500] [--log]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI: idle torch workers sleep

import numpy as np  # noqa: E402

from smsl_train.deploy.commands import ScheduleCommands  # noqa: E402
from smsl_train.deploy.link import JointOrder, RobotLink  # noqa: E402
from smsl_train.deploy.runtime import DeployConfig, Runtime, load_policy  # noqa: E402
from smsl_train.deploy.safety import SafetyConfig  # noqa: E402
from smsl_train.trainer.play import parse_schedule  # noqa: E402

BUDGET_MS = 20.0  # the policy period (robots/solo8.toml: 4 x 5 ms)


def export_untrained(out: Path) -> Path:
    from rsl_rl.utils import resolve_class

    from smsl_train.env import SkillEnv
    from smsl_train.trainer.config import preset
    from smsl_train.trainer.export import export_policy, policy_metadata
    from smsl_train.trainer.runner import rsl_rl_config

    cfg = preset("smsl", "cpu")
    env = SkillEnv(dataclasses.replace(cfg.env, num_envs=16))
    train_cfg = rsl_rl_config(cfg)
    cls, kwargs = resolve_class(train_cfg["actor"])
    actor = cls(env.get_observations(), train_cfg["obs_groups"], "actor", env.num_actions, **kwargs).eval()
    obs = env.get_observations()["policy"]
    export_policy(actor, policy_metadata(env.robot, env.cfg, obs.shape[-1]), out, check_obs=obs)
    return out / "policy.onnx"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=500)
    parser.add_argument("--log", action="store_true", help="also write the per-cycle MCAP")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        policy_path = export_untrained(Path(tmp) / "exported")
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        sim = subprocess.Popen([sys.executable, "-m", "smsl_train.cli", "sim-robot", "--port", str(port),
                                "--duration", "600"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            policy, robot = load_policy(policy_path)
            link = RobotLink(("127.0.0.1", port), JointOrder(robot.joint_names))
            cfg = DeployConfig(safety=dataclasses.replace(SafetyConfig(), startup_s=0.5), connect_timeout_s=120.0,
                               max_cycles=args.cycles)
            seconds = args.cycles * 0.02 + 10
            rt = Runtime(policy, robot, link, ScheduleCommands(parse_schedule(f"quadruped:0.2:{seconds}")), cfg,
                         Path(tmp) / "run.mcap" if args.log else None)
            stamps, compute = [], []

            def on_cycle(k, record):
                stamps.append(time.perf_counter())
                compute.append(record["timing_ms"]["cycle"])

            rt.on_cycle = on_cycle
            rt.run()
            link.close()
        finally:
            sim.terminate()
            sim.wait(30)
    n = args.cycles
    compute = np.asarray(compute[:n])
    periods = np.diff(np.asarray(stamps[:n])) * 1e3
    med = float(np.median(compute))
    p99 = float(np.percentile(compute, 99))
    jitter = float(np.percentile(np.abs(periods - BUDGET_MS), 99))
    print(f"deploy_cycle_compute_median: {med:.3f} ms (reference: the {BUDGET_MS:g} ms budget, ratio "
          f"{med / BUDGET_MS:.3f}; 99th percentile {p99:.3f} ms, ratio {p99 / BUDGET_MS:.3f})")
    print(f"deploy_period_jitter_p99: {jitter:.3f} ms (reference: the {BUDGET_MS:g} ms period, ratio "
          f"{jitter / BUDGET_MS:.3f}; {n} cycles)")


if __name__ == "__main__":
    main()
