"""``smsl-train deploy``: run an exported policy on a robot (the master-board bridge in control
mode, or ``smsl-train sim-robot``) over UDP at the policy's rate, with the safety layer on."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("deploy", help="run an exported policy (policy.onnx + policy.json) on a robot over UDP")
    p.add_argument("policy", help="policy.onnx written by smsl-train export (policy.json beside it)")
    p.add_argument("--robot", required=True, metavar="udp://HOST:PORT",
                   help="the robot's control address (bridge --control, or sim-robot)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--schedule", metavar="FILE", help="commands from a file of skill:velocity:seconds segments")
    src.add_argument("--keyboard", action="store_true", help="commands from the keyboard (the default)")
    src.add_argument("--gamepad", metavar="/dev/input/eventN", help="commands from a gamepad (needs evdev)")
    p.add_argument("--log", metavar="OUT.mcap", help="per-cycle log (raw-log MCAP; smsl-dataset convert reads it)")
    p.add_argument("--mapping", metavar="TOML", help="the bridge's motor channels -> joints (smsl-dataset's format)")
    p.add_argument("--dry-run", action="store_true", help="run the policy and log, send no targets")
    p.add_argument("--sim-clock", action="store_true", help="simulated clock, for sim-robot --lockstep")
    p.add_argument("--startup-s", type=float, default=None, help="seconds from the measured to the default pose")
    p.add_argument("--max-cycles", type=int, default=None, help="stop (with damping) after this many cycles")
    p.add_argument("--connect-timeout", type=float, default=1.0, help="seconds to wait for the first sensor line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import sys

    from dataset_tools.files import InputError
    from dataset_tools.logs.udp import parse_address
    from smsl_train.deploy.commands import GamepadCommands, KeyboardCommands, ScheduleCommands
    from smsl_train.deploy.link import JointOrder, RobotLink
    from smsl_train.deploy.runtime import DeployConfig, Runtime, load_policy
    from smsl_train.deploy.safety import SafetyConfig

    if not args.robot.startswith("udp://"):
        raise InputError(f"--robot '{args.robot}' is not udp://HOST:PORT")
    address = parse_address(args.robot)
    policy, robot = load_policy(args.policy)
    safety = SafetyConfig() if args.startup_s is None else dataclasses.replace(SafetyConfig(),
                                                                                startup_s=args.startup_s)
    if safety.startup_s < 0:
        raise InputError("--startup-s must not be negative")
    cfg = DeployConfig(safety=safety, dry_run=args.dry_run, sim_clock=args.sim_clock,
                       connect_timeout_s=args.connect_timeout, max_cycles=args.max_cycles)
    joints = (JointOrder.from_mapping(args.mapping, robot.joint_names) if args.mapping
              else JointOrder(robot.joint_names))
    if args.schedule:
        commands = ScheduleCommands.from_file(args.schedule)
    elif args.gamepad:
        commands = GamepadCommands.open(args.gamepad)
    else:
        commands = KeyboardCommands()
        print(f"deploy: {KeyboardCommands.HELP}", file=sys.stderr)
    link = RobotLink(address, joints)
    try:
        runtime = Runtime(policy, robot, link, commands, cfg, args.log)
        summary = runtime.run()
    finally:
        link.close()
        if isinstance(commands, KeyboardCommands):
            commands.close()
    print(summary.line())
    return 0
