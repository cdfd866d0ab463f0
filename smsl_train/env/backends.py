"""Which physics backend an environment runs on: ``EnvConfig.backend`` x ``EnvConfig.device``.

Each backend is one module implementing :class:`smsl_train.env.backend.PhysicsBackend`; a new
engine (MuJoCo Warp) is one more module and one more entry in ``BACKENDS``. The GPU packages
are optional (``pip install smsl[gpu]``): a backend's module is imported only when chosen, and
a missing package or device is a user error (one line, exit 2) raised before anything is built.
"""

from __future__ import annotations

import contextlib
import importlib
import io

from dataset_tools.files import InputError

# No torch, jax or mujoco at import: the CLI builds its parsers from BACKENDS without them.

BACKENDS = ("cpu", "mjx")  # cpu: mujoco.batch on C threads; mjx: MuJoCo MJX on JAX
DEVICES = ("cpu", "cuda")


def check_backend(backend: str, device: str) -> None:
    """Raise InputError naming the option when this backend cannot run on this device here."""
    import torch

    if backend not in BACKENDS:
        raise InputError(f"unknown backend '{backend}' (known: {', '.join(BACKENDS)})", "--backend")
    kind = device.partition(":")[0]
    if kind not in DEVICES:
        raise InputError(f"unknown device '{device}' (known: {', '.join(DEVICES)})", "--device")
    if backend == "cpu" and kind != "cpu":
        raise InputError("the cpu backend (mujoco.batch) runs on the CPU only; use --backend mjx for cuda",
                         "--device")
    if kind == "cuda" and not torch.cuda.is_available():
        raise InputError("cuda asked but torch sees no CUDA GPU (a CPU build of torch, or no GPU here)", "--device")
    if backend == "mjx":
        try:
            importlib.import_module("jax")
            with contextlib.redirect_stdout(io.StringIO()):  # its line about the optional MuJoCo Warp
                importlib.import_module("mujoco.mjx")
        except ImportError as exc:
            raise InputError(f"mjx needs jax and mujoco-mjx ({exc}); install them with pip install 'smsl[gpu]'",
                             "--backend") from None
        check_jax_device(device)


def check_jax_device(device: str) -> None:
    """Raise InputError when JAX has no such device (a JAX without its CUDA plugin)."""
    from smsl_train.env.backend_mjx import jax_device

    try:
        jax_device(device)
    except (RuntimeError, IndexError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise InputError(f"JAX has no '{device}' device ({first}); for cuda install JAX's GPU plugin: "
                         "pip install 'smsl[gpu]'", "--device") from None


def on_cpu_physics(env_cfg):
    """An ``EnvConfig`` moved to the reference CPU backend: evaluation and videos run there
    (flat and rough, whatever a policy was trained on; the backends simulate the same physics)."""
    import dataclasses

    return dataclasses.replace(env_cfg, backend="cpu", device="cpu")


def check_physics(cfg) -> None:
    """Raise InputError when an ``EnvConfig`` asks for physics that cannot run here."""
    check_backend(cfg.backend, cfg.device)
    if cfg.backend == "mjx" and cfg.randomization.enabled:
        raise InputError("domain randomisation is not implemented on MJX; use --backend cpu", "--backend mjx")
    if cfg.backend == "mjx" and cfg.terrain == "rough":
        raise InputError("the rough terrain needs --backend cpu: MJX's height-field contacts differ from "
                         "MuJoCo's (docs/gpu.md)", "--backend mjx")


def make_backend(robot, cfg):
    """The physics of an ``EnvConfig`` for a ``robots.spec.RobotSpec``: its backend on its device."""
    check_physics(cfg)
    if cfg.backend == "cpu":
        from smsl_train.env.backend import MujocoBatchBackend

        return MujocoBatchBackend(robot, cfg.num_envs, cfg.terrain, cfg.nthread)
    from smsl_train.env.backend_mjx import MjxBackend

    return MjxBackend(robot, cfg.num_envs, cfg.terrain, cfg.device)
