"""``smsl-train sim-robot``: the training model in MuJoCo behind the bridge's control protocol
(127.0.0.1 only), with latency, sensor noise, IMU bias, friction, added mass and packet loss."""

from __future__ import annotations

import argparse


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"'{text}' is not three comma-separated numbers")
    try:
        return tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not three comma-separated numbers") from None


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim-robot", help="a simulated Solo8 that speaks the bridge's UDP control protocol")
    p.add_argument("--port", type=int, default=9871, help="UDP port on 127.0.0.1 (default 9871)")
    p.add_argument("--lockstep", action="store_true", help="one control period per control line (deploy --sim-clock)")
    p.add_argument("--latency-ms", type=float, default=0.0, help="delay of each control line's effect, 0-40 ms")
    p.add_argument("--joint-pos-noise", type=float, default=0.0, help="rad, uniform +-")
    p.add_argument("--joint-vel-noise", type=float, default=0.0, help="rad/s, uniform +-")
    p.add_argument("--gyro-noise", type=float, default=0.0, help="rad/s, uniform +-")
    p.add_argument("--imu-bias", type=_triple, default=(0.0, 0.0, 0.0), metavar="R,P,Y", help="rad")
    p.add_argument("--gyro-bias", type=_triple, default=(0.0, 0.0, 0.0), metavar="X,Y,Z", help="rad/s")
    p.add_argument("--friction", type=float, default=None, help="ground sliding friction")
    p.add_argument("--added-mass", type=float, default=0.0, help="kg on the base")
    p.add_argument("--packet-loss", type=float, default=0.0, help="probability a line is lost, [0, 1)")
    p.add_argument("--no-height", action="store_true", help="send no base height (the runtime estimates it)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and packet loss (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from smsl_train.deploy.sim_robot import SimRobot, SimRobotConfig

    cfg = SimRobotConfig(port=args.port, lockstep=args.lockstep, latency_s=args.latency_ms / 1e3,
                         joint_pos_noise=args.joint_pos_noise, joint_vel_noise=args.joint_vel_noise,
                         gyro_noise=args.gyro_noise, imu_bias_rpy=args.imu_bias, gyro_bias=args.gyro_bias,
                         friction=args.friction, added_mass=args.added_mass, packet_loss=args.packet_loss,
                         seed=args.seed, send_truth_height=not args.no_height)
    sim = SimRobot(cfg)
    host, port = sim.address
    print(f"sim-robot: listening on udp://{host}:{port} ({'lockstep' if cfg.lockstep else 'real time'})",
          file=sys.stderr, flush=True)
    try:
        sim.serve(args.duration)
    except KeyboardInterrupt:
        pass
    print(f"sim-robot: received {sim.received}, sent {sim.seq} sensor lines", file=sys.stderr)
    return 0
