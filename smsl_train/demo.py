"""The whole chain on the embedded default (what ``make demo`` runs through ``smsl-train demo``):

1. the robot stands under PD (from its default pose and after a 10 cm drop);
2. the shipped policy (``policies/solo8_smsl``, an hour of training) is evaluated on a few agents
   and rendered: what the method reaches;
3. the shipped clips are rebuilt from their keyframe sources, compared byte for byte with the
   committed ones, and validated;
4. a short CPU run of the ``smsl`` preset trains on the rebuilt clips: by default as many
   iterations (at most DEMO_ITERATIONS) as fit the demo's time budget on this machine, measured by
   the shipped policy's evaluation, so a slow machine still finishes in about ten minutes;
5. that policy is evaluated (survival, DTW, correspondence, t-SNE, curves) and rendered to a video;
6. it is exported (TorchScript + ONNX, checked against torch);
7. where the reports, the videos and the exported policy are.

Everything goes into one folder (default ``runs/demo``), replaced by the next demo.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from dataset_tools.files import InputError
from smsl_train.eval.config import EvalConfig

# The most iterations of the demo's training run: ~1.3-2 s each on an idle 2-core machine (1,024
# environments, docs/benchmarks.md). A short run shows the chain, not the skills: those are the
# shipped policy's.
DEMO_ITERATIONS = 250
# The whole demo's wall-clock aim: the training gets what the other stages leave of it.
DEMO_BUDGET_S = 540.0
MIN_TRAIN_S = 60.0  # below this a run is only a few iterations on a slow machine
# The demo's evaluations: the paper's protocol on flat ground with fewer agents (the paper: 500
# per pair on two terrains); the shipped policy's full report is in its folder.
DEMO_EVAL = EvalConfig(agents=32, terrains=("flat",), dtw_agents=8, tsne_agents=2)
MARKER = "demo.json"  # written into the demo folder; a folder without it is never deleted


@dataclass
class DemoResult:
    ok: bool
    folder: Path
    report: Path | None = None
    video: Path | None = None
    exported: Path | None = None


def _stage(k: int, n: int, text: str) -> None:
    print(f"[{k}/{n}] {text}", flush=True)


def prepare_folder(out: Path) -> None:
    """Empty ``out`` for a new demo: only a folder an earlier demo made (its marker file) is cleared."""
    if out.exists():
        if not out.is_dir():
            raise InputError("demo output exists and is not a folder", out)
        if (out / MARKER).is_file():
            shutil.rmtree(out)
        elif any(out.iterdir()):
            raise InputError("demo output folder is not empty and was not made by a demo; choose another --out", out)
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text(json.dumps({"started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}))


def check_robot(robot: str, seconds: float) -> bool:
    import robots
    from robots.checks import simulate_standing

    spec = robots.load(robot)
    model = spec.mujoco_model()
    print(f"      robot {spec.name}: {spec.num_joints} joints {', '.join(spec.joint_names)}")
    print(f"      MuJoCo model: {model.nbody} bodies, {model.ngeom} geoms, {model.nu} PD actuators "
          f"(kp {spec.control.kp}, kd {spec.control.kd}, |tau| <= {spec.torque_limit} N m), "
          f"dt {model.opt.timestep} s, mass {model.body_mass.sum():.3f} kg")
    ok = True
    for drop in (0.0, 0.10):
        result = simulate_standing(spec, seconds=seconds, drop_height=drop)
        ok &= result.finite and result.min_height > 0.15
        print(f"      {result.summary()}")
    print("      " + ("robot stands: OK" if ok else "robot FELL: check the description"))
    return ok


def rebuild_clips(motions: Path, out_dir: Path) -> tuple[list[Path], bool]:
    """Rebuild ``motions/sources/*.toml`` into out_dir, compare with ``motions/<name>.mcap`` and
    validate. Returns the rebuilt clips and whether every one is valid (no error findings)."""
    from dataset_tools.clips.validate import ERROR, validate_file
    from dataset_tools.keyframes import build_clips

    sources = sorted((motions / "sources").glob("*.toml"))
    if not sources:
        raise InputError("no keyframe sources (sources/*.toml) in the motions folder", motions)
    written = build_clips(sources, out_dir, progress=True)
    valid = True
    for path in written:
        shipped = motions / path.name
        if shipped.is_file():
            same = shipped.read_bytes() == path.read_bytes()
            match = "identical to the shipped clip" if same else "DIFFERS from the shipped clip (zstd or writer version?)"
        else:
            match = "no shipped clip of this name"
        report = validate_file(path)
        errors = report.count(ERROR)
        valid &= report.usable and errors == 0
        length = f"{report.frames} frames, {report.duration_s:.1f} s" if report.duration_s is not None else "unreadable"
        print(f"      {path.name}: {length}, {match}; validation "
              f"{report.status}" + (f" ({errors} errors: {', '.join(f.id for f in report.findings)})" if errors else ""))
    return written, valid


def show_shipped(out: Path, eval_cfg: EvalConfig, video_schedule: str | None):
    """Evaluate and render the shipped policy into ``out``; returns its ReportPaths or None
    when the checkout has no shipped policy."""
    from smsl_train.eval.evaluate import evaluate_checkpoint
    from smsl_train.policy_folder import POLICY_DIR

    if not (POLICY_DIR / "config.json").is_file():
        print(f"      no shipped policy in {POLICY_DIR}: skipped")
        return None
    facts = json.loads((POLICY_DIR / "shipped.json").read_text())
    paths = evaluate_checkpoint(POLICY_DIR, out, eval_cfg, video=True, video_schedule=video_schedule)
    shipped = json.loads((POLICY_DIR / "report" / "report.json").read_text())
    print(f"      the SHIPPED policy ({POLICY_DIR.name}: {facts['iterations']:,} iterations, seed {facts['seed']}):")
    _print_survival(json.loads(paths.json.read_text()), f"here, {eval_cfg.agents} agents per pair")
    _print_survival(shipped, f"its report, {facts['report_agents_per_pair']} agents per pair")
    return paths


def _print_survival(report: dict, label: str) -> None:
    for s in report["survival"]:
        names = s["rows_first_skill"]
        pairs = ", ".join(f"{a}->{b} {s['rate'][i][j]:.2f}" for i, a in enumerate(names) for j, b in enumerate(names))
        print(f"      survival on {s['terrain']} ({label}): {pairs}")


def run_demo(out: str | Path = "runs/demo", motions: str | Path = "motions", iterations: int | None = None,
             eval_cfg: EvalConfig = DEMO_EVAL, robot: str = "solo8", seconds: float = 5.0,
             num_envs: int | None = None, video_schedule: str | None = None,
             show_shipped_policy: bool = True) -> DemoResult:
    """The demo's stages (module docstring). ``iterations``: a fixed training length; None sizes
    it to the time budget."""
    from smsl_train.eval.evaluate import evaluate_checkpoint
    from smsl_train.trainer.config import preset
    from smsl_train.trainer.export import export_run
    from smsl_train.trainer.runner import build_runner, load_motions, train

    n = 7
    t0 = time.perf_counter()
    out, motions = Path(out), Path(motions)
    _stage(1, n, "standing checks under PD at the default pose")
    if not check_robot(robot, seconds):
        return DemoResult(False, out)
    prepare_folder(out)
    _stage(2, n, f"evaluate and render the shipped policy ({time.perf_counter() - t0:.0f} s so far)")
    t_shipped = time.perf_counter()
    shipped = show_shipped(out / "shipped", eval_cfg, video_schedule) if show_shipped_policy else None
    # The trained policy's evaluation, video and export repeat the shipped policy's work.
    after_training_s = 1.2 * (time.perf_counter() - t_shipped) + 15.0
    _stage(3, n, f"rebuild and validate the shipped clips ({motions}/sources -> {out / 'motions'})")
    clips, valid = rebuild_clips(motions, out / "motions")
    if not valid:
        print("demo: a rebuilt clip has validation errors")
        return DemoResult(False, out)
    run_dir = out / "run"
    cfg = preset("smsl", "cpu", seed=0)
    if num_envs is not None:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=num_envs))
    time_limit = None
    if iterations is None:
        iterations = DEMO_ITERATIONS
        time_limit = max(MIN_TRAIN_S, DEMO_BUDGET_S - (time.perf_counter() - t0) - after_training_s)
    cfg = dataclasses.replace(cfg, save_interval=max(50, iterations))
    size = f"{iterations} iterations" if time_limit is None else \
        f"up to {iterations} iterations or {time_limit:.0f} s, what this machine's speed leaves of the demo's budget"
    _stage(4, n, f"train the smsl preset: {size} x {cfg.env.num_envs} envs x {cfg.ppo.num_steps_per_env} steps "
                 f"({time.perf_counter() - t0:.0f} s so far; console log in {run_dir / 'train.log'})")
    run_dir.mkdir(parents=True)
    with open(run_dir / "train.log", "a") as log, contextlib.redirect_stdout(log):  # rsl-rl's model printout
        runner = build_runner(cfg, load_motions(clips), log_dir=run_dir, motion_paths=clips)
    checkpoint = train(runner, iterations, progress=True, time_limit_s=time_limit)
    del runner
    _stage(5, n, f"evaluate {checkpoint.name} and render a video ({time.perf_counter() - t0:.0f} s so far)")
    paths = evaluate_checkpoint(checkpoint, out / "eval", eval_cfg, video=True, video_schedule=video_schedule)
    _stage(6, n, f"export the policy ({time.perf_counter() - t0:.0f} s so far)")
    exported, diffs = export_run(run_dir, checkpoint)
    worst = max(diffs.values())
    print(f"      max |action diff| vs torch: TorchScript {diffs['torchscript_max_abs_diff']:.2e}, "
          f"ONNX Runtime {diffs['onnx_max_abs_diff']:.2e}")
    ok = worst <= 1e-5
    _stage(7, n, f"done in {time.perf_counter() - t0:.0f} s")
    if shipped is not None:
        print(f"      the shipped policy: report {shipped.markdown}, video {shipped.video}")
    _print_survival(json.loads(paths.json.read_text()), f"the demo's own {checkpoint.name}, a short run")
    print(f"      report:          {paths.markdown}")
    print(f"      numbers:         {paths.json}")
    print(f"      video:           {paths.video}")
    print(f"      exported policy: {exported / 'policy.onnx'} (and policy.pt, policy.json)")
    print(f"      training run:    {run_dir} (tensorboard --logdir {run_dir})")
    return DemoResult(ok, out, paths.markdown, paths.video, exported)
