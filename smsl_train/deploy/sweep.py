"""Sim-to-sim sweep: the runtime drives ``sim-robot`` through UDP on loopback (lockstep, simulated
clock) under a trot -> biped -> trot schedule, for each latency and noise level; survival and
velocity tracking per setting (``smsl-train deploy-sweep``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from smsl_train.deploy.runtime import DeploySummary

# The runtime, the simulator and torch load in run_one and run_on_sim, so that the CLI's parser
# (which reads the defaults below) stays light.

DEFAULT_SCHEDULE = "quadruped:0.3:7,biped:0.0:6,quadruped:0.3:7"  # 20 s: trot -> biped -> trot
LATENCIES_MS = (0.0, 10.0, 20.0, 40.0)
SETTLE_S = 1.0  # s after a switch that the biped's upright share leaves out (the evaluation's 50 steps)
UPRIGHT_PITCH = 1.0  # rad, nose up (the evaluation's upright rule, EvalConfig)
# Sensor noise levels (uniform +-): "mild" a guess at a Solo8's encoder-velocity and IMU errors
# (not measured on a robot), "paper" the paper's section 5.1 robustness test (joint position
# 0.3 rad, velocity 0.5 rad/s).
NOISE_LEVELS = {
    "none": dict(),
    "mild": dict(joint_pos_noise=0.02, joint_vel_noise=0.5, imu_bias_rpy=(0.02, 0.02, 0.0)),
    "paper": dict(joint_pos_noise=0.3, joint_vel_noise=0.5),
}


@dataclass
class SweepResult:
    latency_ms: float
    noise: str
    survived: bool  # no fall (the training episode's contact rule) and no damping during the schedule
    alive_s: float  # simulated seconds of the schedule before the first fall or damping
    tracking_error: dict  # skill name -> mean |v_t - c_v| m/s over the policy cycles of that skill
    damping_reason: str | None
    cycles: int
    # simulated seconds, before the first fall, in which a terminating link touched the ground
    # inside the contact grace after a skill switch (forgiven, as in training)
    graced_s: float = 0.0
    # share of the living biped-command cycles, from 1 s after the switch, with the nose pitched up
    # at least 1 rad (the evaluation's upright pitch; None: no such cycle). A policy that stays on
    # four feet under the biped command survives but reads 0 here.
    biped_upright: float | None = None
    seed: int = 0  # the simulated robot's noise seed
    # cycles whose reply did not come within the runtime's sim_wait_s: a lockstep sim answers every
    # line, so a count here means a hung or starved simulator, not a robot's dropped packet
    missed_cycles: int = 0

    def row(self) -> str:
        err = "  ".join(f"{k} {v:.3f}" for k, v in self.tracking_error.items())
        return (f"{self.latency_ms:5.0f} ms  {self.noise:7s}  seed {self.seed:<3d} {'yes' if self.survived else 'no ':3s}  "
                f"{self.alive_s:5.1f} s  graced {self.graced_s:4.2f} s  biped up "
                f"{'   -' if self.biped_upright is None else f'{self.biped_upright:4.2f}'}  |v - c_v| {err}"
                + (f"  MISSED {self.missed_cycles} cycles" if self.missed_cycles else ""))


def falls(times, skills, touching, segment_starts, grace_s=(), grace_links=("base",)) -> tuple[list[bool], list[bool]]:
    """The training episode's contact rule on a recorded run: per record (time s, commanded skill,
    link groups touching the ground), whether it is a fall, and whether the contact grace forgave
    it. Within ``grace_s[skill]`` seconds of the start of the record's schedule segment (each is
    a half: a switch of the command, or the policy's start) only ``grace_links`` end the run; at
    other times any terminating link does. Without a grace (a policy trained without one) every
    contact is a fall."""
    fell, graced = [], []
    for t, skill, groups in zip(times, skills, touching, strict=True):
        in_grace = bool(grace_s) and t - segment_start(t, segment_starts) < grace_s[skill] - 1e-9
        hit = bool(groups) and (not in_grace or any(g in grace_links for g in groups))
        fell.append(hit)
        graced.append(bool(groups) and not hit)
    return fell, graced


def segment_start(t: float, segment_starts) -> float:
    """The start (s) of the schedule segment that time ``t`` lies in (0 before the first)."""
    return max((s for s in segment_starts if s <= t + 1e-9), default=0.0)


def with_startup(segments: list, startup_s: float) -> list:
    """The schedule after the start-up ramp: the ramp's time holds the first segment's command."""
    from smsl_train.trainer.play import Segment

    if startup_s <= 0:
        return segments
    return [Segment(segments[0].skill, segments[0].velocity, startup_s), *segments]


def run_on_sim(sim, thread, policy, robot, commands, deploy_cfg, log_path=None) -> tuple[DeploySummary, list[dict]]:
    """Run the runtime against a started sim robot (``sim_robot.start_in_thread``) until the commands
    end; the sim is closed and its thread joined afterwards. Returns (summary, each cycle's record)."""
    from smsl_train.deploy.link import JointOrder, RobotLink
    from smsl_train.deploy.runtime import Runtime

    records = []
    link = RobotLink(sim.address, JointOrder(robot.joint_names))
    try:
        rt = Runtime(policy, robot, link, commands, deploy_cfg, log_path)
        rt.on_cycle = lambda k, r: records.append(r)
        summary = rt.run()
    finally:
        link.close()
        sim.close()
        thread.join(5)
    return summary, records


def run_one(policy_path, latency_ms: float, noise: str, schedule: str = DEFAULT_SCHEDULE,
            deploy_cfg=None, seed: int = 0) -> SweepResult:
    import numpy as np  # here, not at module level: the CLI parser reads this module's constants

    from smsl_train.deploy.commands import ScheduleCommands
    from smsl_train.deploy.runtime import DeployConfig, load_policy
    from smsl_train.deploy.sim_robot import SimRobotConfig, start_in_thread
    from smsl_train.env.config import SKILLS
    from smsl_train.trainer.play import parse_schedule

    deploy_cfg = deploy_cfg or DeployConfig(sim_clock=True)

    policy, robot = load_policy(policy_path)
    cfg = SimRobotConfig(port=0, lockstep=True, latency_s=latency_ms / 1e3, seed=seed, **NOISE_LEVELS[noise])
    startup = deploy_cfg.safety.startup_s
    segments = with_startup(parse_schedule(schedule), startup)
    sim, thread = start_in_thread(cfg)
    summary, records = run_on_sim(sim, thread, policy, robot, ScheduleCommands(segments),
                                  dataclasses.replace(deploy_cfg, sim_clock=True))
    truth = sim.truth
    n = min(len(records), len(truth.t))
    policy_rows = [k for k in range(n) if records[k]["mode"] == "policy"]
    # the training rule's halves: the policy's start after the ramp, then each schedule segment
    starts = list(np.cumsum([0.0] + [s.seconds for s in segments])[1:-1])
    fell, graced = falls([records[k]["t"] for k in range(n)], [records[k]["command"]["skill"] for k in range(n)],
                         truth.touching[:n], starts, policy.metadata.get("contact_grace_s", ()),
                         policy.metadata.get("contact_grace_links", ("base",)))
    dead = [k for k in range(n) if records[k]["t"] >= startup and (fell[k] or records[k]["mode"] == "damp")
            and records[k]["reason"] != "command source ended"]
    end_t = sum(s.seconds for s in segments)
    alive = (records[dead[0]]["t"] if dead else end_t) - startup
    last = dead[0] if dead else n
    biped = SKILLS.index("biped")
    steady = [k for k in policy_rows if k < last and records[k]["command"]["skill"] == biped
              and records[k]["t"] - segment_start(records[k]["t"], starts) >= SETTLE_S]
    upright = float(np.mean([truth.pitch[k] >= UPRIGHT_PITCH for k in steady])) if steady else None
    cycle_s = float(policy.metadata["policy_dt"])  # one record per control cycle
    graced_s = cycle_s * sum(1 for k in range(last) if graced[k] and records[k]["t"] >= startup)
    errors = {}
    for skill, name in enumerate(SKILLS):
        rows = [k for k in policy_rows if records[k]["command"]["skill"] == skill]
        if rows:
            errors[name] = float(np.mean([abs(truth.forward_velocity[k] - records[k]["command"]["velocity"])
                                          for k in rows]))
    reason = summary.damping_reason
    return SweepResult(latency_ms, noise, not dead, alive, errors, reason, summary.cycles, graced_s, upright, seed,
                       summary.missed_cycles)


def noise_seeds(noise: str, seeds: int) -> range:
    """The seeds a condition runs: ``seeds`` of them with sensor noise; one without, since a
    lockstep run without noise is deterministic and every seed would repeat it."""
    return range(1 if not NOISE_LEVELS[noise] else seeds)


def sweep(policy_path, latencies=LATENCIES_MS, noises=tuple(NOISE_LEVELS), schedule: str = DEFAULT_SCHEDULE,
          report=None, seeds: int = 1) -> list[SweepResult]:
    out = []
    for noise in noises:
        for latency in latencies:
            for seed in noise_seeds(noise, seeds):
                r = run_one(policy_path, latency, noise, schedule, seed=seed)
                out.append(r)
                if report is not None:
                    report(r)
    return out


def survival_by_condition(results: list[SweepResult]) -> list[str]:
    """One line per (latency, noise): how many of its runs lived the whole schedule, and the range
    of their time alive."""
    groups: dict[tuple[float, str], list[SweepResult]] = {}
    for r in results:
        groups.setdefault((r.latency_ms, r.noise), []).append(r)
    lines = []
    for (latency, noise), rs in groups.items():
        alive = [r.alive_s for r in rs]
        lines.append(f"{latency:5.0f} ms  {noise:7s}  lived {sum(r.survived for r in rs)} of {len(rs)}  "
                     f"alive {min(alive):.1f}-{max(alive):.1f} s")
    return lines
