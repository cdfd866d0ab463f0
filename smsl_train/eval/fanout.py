"""Run an experiment's independent jobs (one preset x seed each) one after the other, in parallel
process slots on this machine, or on a Slurm cluster through submitit, and collect each job's
result or the one line saying why it failed; a failed job never stops the others.

    jobs = [Job("smsl seed 0", train_and_evaluate, (...)), ...]
    results = run_jobs(jobs, Launcher("local", parallel=2), folder)
    results["smsl seed 0"]  # the function's return value, or a JobFailed

Local, ``parallel`` 1: the jobs run in this process, in order (the behaviour before fan-out).
Local, ``parallel`` > 1: each job runs in its own fresh process (spawn), at most ``parallel`` at a
time, its console output in ``<folder>/logs/<job>.log``; a process that dies (a crash, a kill)
fails its job only. On a machine with GPUs each slot sees one of them (CUDA_VISIBLE_DEVICES,
slot k the k-th GPU modulo their number), so N slots on N GPUs train one job per GPU. Slurm: one submitit job per experiment job (an array, at most ``parallel``
running at once); submitit is imported only here and only then (``pip install smsl[slurm]``).
"""

from __future__ import annotations

import os
import pickle
import re
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from dataset_tools.files import InputError


@dataclass(frozen=True)
class Job:
    name: str  # how the report and the console name it, e.g. "no-sta seed 1"
    fn: Callable  # a module-level function (it is pickled for other processes)
    args: tuple = ()


@dataclass(frozen=True)
class JobFailed:
    name: str
    reason: str  # one line


@dataclass(frozen=True)
class Launcher:
    kind: str = "local"  # local | slurm
    parallel: int = 1  # jobs at once: process slots here, or the Slurm array's parallelism
    # submitit's executor: "slurm" on a cluster; "local" runs the same submitit path in local
    # processes (to try a Slurm setup without a cluster)
    cluster: str = "slurm"
    slurm: dict = field(default_factory=dict)  # submitit parameters, e.g. {"slurm_partition": "gpu", "timeout_min": 600}

    def __post_init__(self):
        if self.kind not in ("local", "slurm"):
            raise InputError(f"must be local or slurm, is {self.kind!r}", "--launcher")
        if self.parallel < 1:
            raise InputError(f"must be at least 1, is {self.parallel}", "--jobs")


def run_jobs(jobs: Sequence[Job], launcher: Launcher, folder: str | Path,
             on_done: Callable[[str, object], None] | None = None) -> dict[str, object]:
    """Each job's result (or JobFailed), keyed and ordered by job name. ``on_done(name, result)``
    is called as each job ends."""
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise ValueError(f"job names must be unique: {names}")
    folder = Path(folder)
    done = on_done or (lambda name, result: None)
    if launcher.kind == "slurm":
        results = _run_submitit(jobs, launcher, folder, done)
    elif launcher.parallel == 1:
        results = {}
        for job in jobs:
            results[job.name] = _call(job)
            done(job.name, results[job.name])
    else:
        results = _run_processes(jobs, launcher.parallel, folder, done)
    return {name: results[name] for name in names}


def _call(job: Job) -> object:
    try:
        return job.fn(*job.args)
    except Exception as exc:  # the job's failure is its result; KeyboardInterrupt still stops all
        return JobFailed(job.name, one_line(exc))


def one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def log_name(name: str) -> str:
    return re.sub(r"[^\w.-]+", "_", name).strip("_") + ".log"


# --- local processes ---

def _child(job: Job, result_path: str, log_path: str, gpu: str | None = None) -> None:
    """A job's process: output to its log file (the C libraries' too), result pickled to a file;
    ``gpu``: the one GPU it sees."""
    if gpu is not None:
        os.environ["CUDA_VISIBLE_DEVICES"] = gpu
    with open(log_path, "ab", buffering=0) as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
    sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115 (the process's own streams)
    sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
    try:
        result = job.fn(*job.args)
    except Exception as exc:
        traceback.print_exc()
        result = JobFailed(job.name, one_line(exc))
    tmp = result_path + ".partial"
    with open(tmp, "wb") as fh:
        pickle.dump(result, fh)
    os.replace(tmp, result_path)


def _run_processes(jobs: Sequence[Job], parallel: int, folder: Path, done) -> dict[str, object]:
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")  # a fresh interpreter per job: no state carried between jobs
    logs = folder / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    pending = list(jobs)
    running: dict[str, tuple] = {}
    results: dict[str, object] = {}
    gpus = visible_gpus()
    slot_of: dict[str, int] = {}
    try:
        while pending or running:
            while pending and len(running) < parallel:
                job = pending.pop(0)
                slot = min(set(range(parallel)) - set(slot_of.values()))
                slot_of[job.name] = slot
                result_path = logs / (log_name(job.name)[:-4] + ".result")
                result_path.unlink(missing_ok=True)
                log_path = logs / log_name(job.name)
                log_path.unlink(missing_ok=True)
                gpu = gpus[slot % len(gpus)] if gpus else None
                proc = ctx.Process(target=_child, args=(job, str(result_path), str(log_path), gpu), name=job.name)
                proc.start()
                running[job.name] = (proc, result_path, log_path)
            for name, (proc, result_path, log_path) in list(running.items()):
                if proc.is_alive():
                    continue
                proc.join()
                if result_path.is_file():
                    with open(result_path, "rb") as fh:
                        results[name] = pickle.load(fh)
                    result_path.unlink()
                else:
                    how = (f"killed by signal {-proc.exitcode}" if proc.exitcode < 0
                           else f"exit status {proc.exitcode}")
                    results[name] = JobFailed(name, f"its process ended without a result ({how}; log: {log_path})")
                del running[name]
                del slot_of[name]
                done(name, results[name])
            time.sleep(0.1)
    finally:
        for proc, _, _ in running.values():  # Ctrl-C: stop the jobs still running
            proc.terminate()
            proc.join()
    return results


def visible_gpus() -> list[str]:
    """The GPUs this process may hand to job slots (CUDA_VISIBLE_DEVICES' entries, or 0..n-1)."""
    listed = os.environ.get("CUDA_VISIBLE_DEVICES")
    if listed is not None:
        return [g for g in listed.split(",") if g.strip()]
    import torch

    return [str(i) for i in range(torch.cuda.device_count())] if torch.cuda.is_available() else []


# --- Slurm (submitit) ---

def _run_submitit(jobs: Sequence[Job], launcher: Launcher, folder: Path, done) -> dict[str, object]:
    try:
        import submitit
    except ImportError:
        raise InputError("needs submitit (pip install 'smsl[slurm]' or pip install submitit)",
                         "--launcher slurm") from None
    executor = submitit.AutoExecutor(folder=folder / "submitit" / "%j", cluster=launcher.cluster)
    params = dict(launcher.slurm)
    if launcher.cluster == "slurm":
        params.setdefault("slurm_array_parallelism", launcher.parallel)
    executor.update_parameters(**params)
    with executor.batch():  # one Slurm array for all jobs
        handles = [(job, executor.submit(_call_for_submitit, job)) for job in jobs]
    results = {}
    for job, handle in handles:
        try:
            results[job.name] = handle.result()
        except Exception as exc:  # submitit's FailedJobError / UncompletedJobError: the job did not finish
            lines = [line for line in str(exc).strip().splitlines() if line.strip()]
            reason = lines[-1] if lines else type(exc).__name__
            results[job.name] = JobFailed(job.name, f"{type(exc).__name__}: {reason} (job {handle.job_id})")
        done(job.name, results[job.name])
    return results


def _call_for_submitit(job: Job) -> object:
    """The Slurm job's function: a failure comes back as its JobFailed (one line), not as a
    submitit error with the remote traceback."""
    return _call(job)
