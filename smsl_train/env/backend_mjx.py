"""The MuJoCo MJX (JAX) physics backend: the same model as :class:`MujocoBatchBackend`, stepped
on a GPU (or on JAX's CPU platform, for the tests) with the state kept on the device.

One policy step is one compiled call: the PD targets are written, ``mjx.step`` runs the
substeps inside ``jax.lax.fori_loop`` over all simulations at once (``jax.vmap``), and a
simulation whose state became non-finite or huge is put back to the model's defaults, as
``mj_step`` does (it is reported failed and the environment resets it). Subset writes (resets,
pushes) and the derived-quantity passes take a fixed-shape mask of the simulations, so each
function compiles once per number of environments, whatever the subset.

The torch code above reads the arrays through DLPack: on CUDA (and on JAX-CPU with torch on the
CPU) the tensors share the device buffers of the current ``mjx.Data``, no copy. Each step makes
new arrays (JAX arrays are immutable), so the properties wrap the current ones; they are
read-only to the caller, as the CPU backend's derived arrays are.

Differences to the CPU backend, measured against it (docs/gpu.md): MJX runs in float32 (the
state tensors are float32, not float64); the rough height field collides through MJX's own
height-field routine, whose contacts differ from C MuJoCo's (see ``ROUGH_TERRAIN``); per-episode
domain randomisation is not implemented here and is refused.

JAX is imported only when this module is, so the CPU install does not need it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import io
import os
import tempfile
from collections.abc import Callable
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import torch

from robots.spec import RobotSpec
from smsl_train.env.backend import RESET_TIME, TerrainHeight, link_contact_layout, set_robot_fields

# mujoco.mjx tries to import MuJoCo Warp and prints a line when it is not installed; the JAX
# implementation used here does not need it.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

BAD_VALUE = 1e10  # mjMAXVAL: mj_step resets a simulation whose qpos, qvel or qacc leaves +-1e10 (mju_isBad)
# Not accepted: MJX's height-field contacts differ from C MuJoCo's (one policy step from 200 clip
# states on the rough patch: 30 % of them more than 1e-4 rad apart, the worst 7.4e-2 rad; flat:
# none of 1,000), so training there would not be the physics that the CPU backend and the
# evaluation use. True only for measuring that difference.
ROUGH_TERRAIN = False


def jax_cache_dir() -> Path:
    """Persistent compilation cache: ``$SMSL_JAX_CACHE_DIR`` or ``~/.cache/smsl/jax``. Not under
    ``$SMSL_CACHE_DIR`` (the tests point that at a fresh folder per run): the entries are keyed by
    everything that shapes the code, and a cold compile costs minutes on a 2-core CPU."""
    env = os.environ.get("SMSL_JAX_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "smsl" / "jax"


def configure_jax() -> None:
    """Turn on JAX's persistent compilation cache (before the first compilation)."""
    jax.config.update("jax_compilation_cache_dir", str(jax_cache_dir()))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def jax_device(device: str) -> jax.Device:
    """The JAX device for a torch device name ("cpu" or "cuda[:k]"). Raises RuntimeError when
    JAX has no such platform (a JAX without the CUDA plugin)."""
    kind, _, index = device.partition(":")
    platform = "gpu" if kind == "cuda" else kind
    devices = jax.devices(platform)
    return devices[int(index or 0)]


def _where_rows(mask: jax.Array, new, old):
    """Rows of ``new`` where mask (N,) is set, else those of ``old``; any pytree of (N, ...) leaves.
    ``new`` leaves may lack the leading N (one value for every selected row)."""

    def pick(n, o):
        shape = (o.shape[0],) + (1,) * (o.ndim - 1)
        return jnp.where(mask.reshape(shape), n, o)

    return jax.tree.map(pick, new, old)


def _bad(x: jax.Array) -> jax.Array:
    return ~jnp.all(jnp.isfinite(x) & (jnp.abs(x) < BAD_VALUE), axis=-1)


def _policy_step(mx: mjx.Model, dx: mjx.Data, fresh: mjx.Data, ctrl: jax.Array, substeps: int):
    """All substeps of every simulation; failed ones go back to the model's defaults (time 0)."""
    step = jax.vmap(mjx.step, in_axes=(None, 0))
    dx = jax.lax.fori_loop(0, substeps, lambda _, d: step(mx, d), dx.replace(ctrl=ctrl))
    failed = _bad(dx.qpos) | _bad(dx.qvel) | _bad(dx.qacc)
    return _where_rows(failed, fresh, dx), failed


def _set_state(dx: mjx.Data, fresh: mjx.Data, mask: jax.Array, qpos: jax.Array, qvel: jax.Array):
    """mj_resetData of the masked rows (warm starts, forces, activations), then their state."""
    n = qpos.shape[0]
    new = jax.tree.map(lambda f: jnp.broadcast_to(f, (n, *f.shape)), fresh)
    new = new.replace(qpos=qpos, qvel=qvel, ctrl=qpos[:, 7:], time=jnp.full((n,), RESET_TIME, dx.time.dtype))
    return _where_rows(mask, new, dx)


def _forward(mx: mjx.Model, dx: mjx.Data, mask: jax.Array, positions_only: bool):
    """Derived quantities of the masked rows: kinematics only, or mj_forward (contacts, sensors)."""
    fn = mjx.kinematics if positions_only else mjx.forward
    return _where_rows(mask, jax.vmap(fn, in_axes=(None, 0))(mx, dx), dx)


def _add_base_velocity(dx: mjx.Data, dv: jax.Array):
    return dx.replace(qvel=dx.qvel.at[:, :3].add(dv))


def model_key(model: mujoco.MjModel) -> str:
    """Hash of the compiled model (mjx.Model's static fields, e.g. geom types, shape the code)."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return hashlib.sha256(buffer.tobytes()).hexdigest()


_SOURCE = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
_MJX_VERSION = importlib.metadata.version("mujoco-mjx")


def compiled(name: str, fn: Callable, args: tuple, key: str) -> Callable:
    """``fn`` jitted for arguments shaped like ``args`` (pytrees of arrays; the result has the
    structure of ``fn``'s), traced once and kept on disk as a ``jax.export`` artifact.

    Tracing mjx.step through vmap and the solver's loops is Python work of ~20-60 s per function
    on a CPU core, paid again by every process even when XLA's persistent cache has the compiled
    code; the exported StableHLO skips it (then XLA's cache skips the compile). The file name
    hashes everything the trace depends on: the model, the shapes, jax, mujoco-mjx and this file."""
    leaves, treedef = jax.tree.flatten(args)
    platform = leaves[0].devices().pop().platform
    # (str(treedef) is not stable across processes: the model's static fields are in it)
    signature = repr((name, key, treedef.num_leaves, [(x.shape, str(x.dtype)) for x in leaves], platform,
                      jax.__version__, mujoco.__version__, _MJX_VERSION, _SOURCE))
    path = jax_cache_dir() / "exported" / f"{name}-{hashlib.sha256(signature.encode()).hexdigest()[:24]}.bin"
    out_treedef = None

    def flat(*flat_args):
        nonlocal out_treedef
        out, out_treedef_traced = jax.tree.flatten(fn(*jax.tree.unflatten(treedef, flat_args)))
        out_treedef = out_treedef_traced
        return out

    exported = None
    if path.is_file():
        try:
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a damaged or foreign entry is traced again, never trusted
            path.unlink(missing_ok=True)
    if exported is None:
        specs = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves]
        exported = jax.export.export(jax.jit(flat))(*specs)
        _write_atomically(path, exported.serialize())
    call = jax.jit(exported.call)
    if out_treedef is None:  # read from disk: the structure of the result without tracing fn
        out_treedef = _result_structure(name, args)

    def run(*run_args):
        return jax.tree.unflatten(out_treedef, call(*jax.tree.leaves(run_args)))

    return run


def _result_structure(name: str, args: tuple):
    """The pytree structure of each compiled function's result, from its arguments."""
    dx = args[1] if name.startswith(("policy_step", "forward")) else args[0]
    if name.startswith("policy_step"):
        return jax.tree.structure((dx, 0))
    return jax.tree.structure(dx)


def _write_atomically(path: Path, data: bytes) -> None:
    """A missing entry only costs the trace next time: any failure to write is ignored."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


class MjxBackend:
    """N Solo8 simulations stepped by MuJoCo MJX on one JAX device (``device``: "cuda" or "cpu")."""

    def __init__(
        self,
        robot: RobotSpec,
        num_envs: int,
        terrain: str = "flat",
        device: str = "cpu",
        model: mujoco.MjModel | None = None,
    ):
        if terrain == "rough" and not ROUGH_TERRAIN:
            raise ValueError(
                "--backend mjx: the rough terrain is not supported (MJX's height-field contacts differ from "
                "MuJoCo's, docs/gpu.md); use --backend cpu for rough"
            )
        configure_jax()
        set_robot_fields(self, robot, num_envs, terrain, model)
        self.device = torch.device(device)
        self.jax_device = jax_device(device)
        m = self.model
        self.mx = mjx.put_model(m, device=self.jax_device)
        self._model_key = model_key(m)
        self._compiled: dict[str, Callable] = {}
        # One default data (mj_resetData); rows are reset to it. The stand keyframe starts all.
        self._fresh = mjx.make_data(self.mx, device=self.jax_device)
        key = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, key, m.key("stand").id)
        batched = jax.tree.map(lambda f: jnp.broadcast_to(f, (num_envs, *f.shape)), self._fresh)
        self.dx = batched.replace(
            qpos=jnp.tile(jnp.asarray(key.qpos, dtype=self._fresh.qpos.dtype), (num_envs, 1)),
            ctrl=jnp.tile(jnp.asarray(key.ctrl, dtype=self._fresh.ctrl.dtype), (num_envs, 1)),
        )
        self.dx = jax.device_put(self.dx, self.jax_device)

        self.foot_site_ids = torch.tensor([m.site(f).id for f in robot.foot_frames], device=self.device)
        self.touch_adr = torch.tensor(
            [int(m.sensor_adr[m.sensor(f"{f}_touch").id]) for f in robot.foot_frames], device=self.device
        )
        names, groups = link_contact_layout(m, robot)
        self.link_contact_names = names
        self.link_contact_groups = groups
        self.contact_adr = torch.tensor(
            [int(m.sensor_adr[m.sensor(f"{n}_contact").id]) for n in names], device=self.device
        )
        self.ground_geom = m.geom("ground").id
        self.terrain = TerrainHeight(m, self.ground_geom, self.device)

    # --- torch views of the current device arrays (DLPack, no copy) ---
    def _view(self, array: jax.Array) -> torch.Tensor:
        return torch.from_dlpack(array)

    def _to_jax(self, tensor: torch.Tensor, dtype) -> jax.Array:
        tensor = tensor.to(self.device, dtype=getattr(torch, jnp.dtype(dtype).name)).contiguous()
        return jax.dlpack.from_dlpack(tensor)

    @property
    def qpos(self) -> torch.Tensor:
        return self._view(self.dx.qpos)

    @property
    def qvel(self) -> torch.Tensor:
        return self._view(self.dx.qvel)

    @property
    def foot_pos(self) -> torch.Tensor:
        return self._view(self.dx.site_xpos)[:, self.foot_site_ids]

    @property
    def foot_force(self) -> torch.Tensor:
        return self._view(self.dx.sensordata)[:, self.touch_adr]

    @property
    def link_contacts(self) -> torch.Tensor:
        return self._view(self.dx.sensordata)[:, self.contact_adr]

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        return self.terrain(xy)

    def terrain_half_size(self) -> float | None:
        return self.terrain.half_size

    # --- stepping and resets ---
    def set_targets(self, targets: torch.Tensor) -> None:
        self.dx = self.dx.replace(ctrl=self._to_jax(targets, self.dx.ctrl.dtype))

    def step(self) -> torch.Tensor:
        """All substeps. A simulation fails when its state became non-finite or huge (it is then
        back at the model's defaults, as mj_step leaves it)."""
        self.dx, failed = self._call(f"policy_step_{self.substeps}", partial(_policy_step, substeps=self.substeps),
                                     self.mx, self.dx, self._fresh, self.dx.ctrl)
        return self._view(failed)

    def _call(self, name: str, fn: Callable, *args):
        run = self._compiled.get(name)
        if run is None:
            run = self._compiled[name] = compiled(name, fn, args, self._model_key)
        return run(*args)

    def _mask(self, ids: torch.Tensor) -> jax.Array:
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[ids.to(self.device)] = True
        return jax.dlpack.from_dlpack(mask)

    def _scatter(self, ids: torch.Tensor, rows: torch.Tensor, current: jax.Array) -> jax.Array:
        """A full (N, ...) array: ``rows`` at ids, zeros elsewhere (masked writes ignore those)."""
        full = torch.zeros((self.num_envs, *rows.shape[1:]), dtype=rows.dtype, device=self.device)
        full[ids.to(self.device)] = rows.to(self.device)
        return self._to_jax(full, current.dtype)

    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        if len(ids) == 0:
            return
        self.dx = self._call(
            "set_state", _set_state, self.dx, self._fresh, self._mask(ids), self._scatter(ids, qpos, self.dx.qpos),
            self._scatter(ids, qvel, self.dx.qvel),
        )

    def forward(self, ids: torch.Tensor, positions_only: bool = False) -> None:
        if len(ids) == 0:
            return
        name = "forward_positions" if positions_only else "forward"
        self.dx = self._call(name, partial(_forward, positions_only=positions_only), self.mx, self.dx, self._mask(ids))

    def add_base_velocity(self, ids: torch.Tensor, dv: torch.Tensor) -> None:
        """Push: add a world-frame linear velocity (n, 3) m/s to the bases of ids."""
        self.dx = self._call("add_base_velocity", _add_base_velocity, self.dx, self._scatter(ids, dv, self.dx.qvel))

    # --- per-simulation model parameters (domain randomisation): not implemented ---
    def _no_randomization(self, what: str):
        raise ValueError(
            f"--backend mjx: domain randomisation ({what}) is not implemented for MJX; use --backend cpu"
        )

    def set_ground_friction(self, ids: torch.Tensor, friction: torch.Tensor) -> None:
        self._no_randomization("ground friction")

    def set_added_base_mass(self, ids: torch.Tensor, added: torch.Tensor) -> None:
        self._no_randomization("added base mass")

    def set_pd_scale(self, ids: torch.Tensor, kp_scale: torch.Tensor, kd_scale: torch.Tensor) -> None:
        self._no_randomization("PD gains")


def numpy_state(backend: MjxBackend) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) of every simulation on the host, float64 (tests and benchmarks)."""
    return np.asarray(backend.dx.qpos, dtype=np.float64), np.asarray(backend.dx.qvel, dtype=np.float64)
