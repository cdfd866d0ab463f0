"""Export the actor (with its observation normaliser, deterministic mean action) for deployment.

Writes into a folder:
  policy.pt     TorchScript; metadata JSON as the extra file ``metadata.json``
  policy.onnx   ONNX (opset 18), input "obs" (B, 32), output "actions" (B, 8); the same
                metadata JSON as the model property ``smsl.metadata``
  policy.json   the metadata: joint order, default pose (rad), action scale (target = default +
                scale x action), control rate, observation layout (name, columns, scale, unit)
and checks that TorchScript and ONNX Runtime give the actions of the in-Python actor.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from dataset_tools.files import write_atomic, write_text_atomic
from smsl_train.env.config import SKILLS, EnvConfig
from smsl_train.env.observations import layout_slices, policy_layout

METADATA_KEY = "smsl.metadata"


def observation_layout(env_cfg: EnvConfig) -> list[dict]:
    sc = env_cfg.obs_scales
    info = {
        "base_quat": ("x y z w, sign with w >= 0", 1.0, ""),
        "base_height": ("base origin above the ground under it", sc.base_height, "m"),
        "joint_pos": ("joint position minus the default pose, robot joint order", sc.joint_pos, "rad"),
        "joint_vel": ("joint velocity, robot joint order", sc.joint_vel, "rad/s"),
        "last_action": ("previous action (clipped)", 1.0, ""),
        "command": (f"[c_v (m/s), one-hot skill {list(SKILLS)}]", 1.0, ""),
        "base_ang_vel": ("base angular velocity, base frame (IMU gyro)", sc.base_ang_vel, "rad/s"),
        "gait_clock": (f"[sin, cos] of 2 pi f t, f = {env_cfg.gait_clock_hz:g} Hz (gait_clock_hz), t s since the "
                       + ("last skill switch or the episode start (deploy: since the skill command last changed "
                          "or the policy took over)" if env_cfg.gait_clock_restarts_at_switch else
                          "episode start (deploy: since the policy took over)"), 1.0, ""),
    }
    out = []
    for name, sl in layout_slices(policy_layout(env_cfg.policy_base_ang_vel, env_cfg.gait_clock_hz > 0)).items():
        text, scale, unit = info[name]
        out.append({"name": name, "start": sl.start, "stop": sl.stop, "scale": scale, "unit": unit,
                    "description": text})
    return out


def policy_metadata(robot, env_cfg: EnvConfig, obs_dim: int, extra: dict | None = None) -> dict:
    return {
        "robot": robot.name,
        "joint_names": list(robot.joint_names),
        "default_pose": [float(v) for v in robot.default_pose],
        "action_scale": float(robot.control.action_scale),
        "action_clip": float(env_cfg.action_clip),
        "policy_dt": float(robot.control.policy_dt),
        "observation_dim": int(obs_dim),
        "observation_layout": observation_layout(env_cfg),
        "skills": list(SKILLS),
        **({"gait_clock_hz": float(env_cfg.gait_clock_hz)} if env_cfg.gait_clock_hz > 0 else {}),
        **({"gait_clock_restarts_at_switch": True} if env_cfg.gait_clock_restarts_at_switch else {}),
        # How training judged a fall right after a skill switch: the sim-to-sim sweep applies the
        # same rule (deploy/sweep.py); the runtime does not use it.
        **({"contact_grace_s": [float(g) for g in env_cfg.terminations.contact_grace_s],
            "contact_grace_links": list(env_cfg.terminations.contact_grace_links)}
           if any(g > 0 for g in env_cfg.terminations.contact_grace_s) else {}),
        **(extra or {}),
    }


def export_policy(actor, metadata: dict, out_dir: str | Path, check_obs: torch.Tensor | None = None) -> dict:
    """Write policy.pt, policy.onnx and policy.json for an rsl-rl MLPModel actor.

    ``check_obs`` (B, obs_dim): observations on which the exported models must reproduce the actor's
    deterministic actions (default: 64 random observations). Returns the largest differences.
    """
    import onnx
    import onnxruntime as ort

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta_json = json.dumps(metadata, indent=1)
    obs_dim = metadata["observation_dim"]

    jit_model = torch.jit.script(actor.as_jit().to("cpu").eval())
    write_atomic(out / "policy.pt", lambda p: jit_model.save(str(p), _extra_files={"metadata.json": meta_json}))

    onnx_model = actor.as_onnx().to("cpu").eval()

    def write_onnx(p: Path) -> None:
        torch.onnx.export(onnx_model, (torch.zeros(1, obs_dim),), str(p), input_names=["obs"],
                          output_names=["actions"], opset_version=18, dynamo=False,
                          dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}})
        model = onnx.load(str(p))
        entry = model.metadata_props.add()
        entry.key, entry.value = METADATA_KEY, meta_json
        onnx.save(model, str(p))

    write_atomic(out / "policy.onnx", write_onnx)
    write_text_atomic(out / "policy.json", meta_json)

    if check_obs is None:
        check_obs = torch.randn(64, obs_dim, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        was_training = actor.training
        actor.eval()
        group = actor.obs_groups[0]
        reference = actor(TensorDict({group: check_obs}, batch_size=[len(check_obs)]))  # the actor in Python
        actor.train(was_training)
        scripted = torch.jit.load(str(out / "policy.pt"))(check_obs)
    session = ort.InferenceSession(str(out / "policy.onnx"), providers=["CPUExecutionProvider"])
    onnx_actions = session.run(["actions"], {"obs": check_obs.numpy().astype(np.float32)})[0]
    diffs = {
        "torchscript_max_abs_diff": float((scripted - reference).abs().max()),
        "onnx_max_abs_diff": float(np.abs(onnx_actions - reference.numpy()).max()),
    }
    return diffs


def export_run(run_dir: str | Path, checkpoint: str | Path | None = None, out_dir: str | Path | None = None,
               ) -> tuple[Path, dict]:
    """Export a run's checkpoint (default: the newest) into ``out_dir`` (default <run>/exported),
    checked on 64 real observations of the run's env (random start poses). Returns the folder and
    the largest action differences of TorchScript and ONNX Runtime against the actor."""
    import dataclasses

    from smsl_train.env import SkillEnv
    from smsl_train.trainer.runner import load_actor, read_run_config, resolve_checkpoint

    cfg, _ = read_run_config(run_dir, need_clips=False)
    checkpoint = resolve_checkpoint(run_dir, checkpoint)
    env = SkillEnv(dataclasses.replace(cfg.env, num_envs=64))
    actor = load_actor(checkpoint, cfg, env)
    obs = env.get_observations()["policy"]
    meta = policy_metadata(env.robot, env.cfg, obs.shape[-1], {"checkpoint": checkpoint.name, "preset": cfg.name})
    out = Path(out_dir) if out_dir is not None else Path(run_dir) / "exported"
    return out, export_policy(actor, meta, out, check_obs=obs)


def load_metadata(path: str | Path) -> dict:
    """Metadata of an exported policy.pt or policy.onnx."""
    path = Path(path)
    if path.suffix == ".onnx":
        import onnx

        props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
        return json.loads(props[METADATA_KEY])
    files = {"metadata.json": ""}
    torch.jit.load(str(path), _extra_files=files)
    return json.loads(files["metadata.json"])
