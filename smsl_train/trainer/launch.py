"""Start a data-parallel run on this machine: ``smsl-train train --nproc N`` runs torchrun's
launcher (torch.distributed.run, standalone rendezvous on a free local port) on
``python -m smsl_train.cli <the same arguments>``, one process per rank. Several machines use
torchrun itself (docs/distributed.md). A rank that fails ends the run with one line naming it;
torchrun's own failure report and log lines are kept off the console."""

from __future__ import annotations

import logging
import os
import signal
import sys

from smsl_train.trainer.distributed import PEER_LOST_EXIT

# Seconds torchrun gives the ranks to end after a signal or a failed rank before it kills them:
# time for the iteration that is running and rank 0's checkpoint (torchrun's default: 30).
SHUTDOWN_TIMEOUT_S = 120


def launch_local(nproc: int, argv: list[str]) -> int:
    """Run ``smsl-train <argv>`` in ``nproc`` processes here; the exit status of the run (0, the
    first failed rank's status, 130 on Ctrl-C)."""
    import uuid

    from torch.distributed import run as torchrun
    from torch.distributed.elastic.multiprocessing.api import SignalException
    from torch.distributed.elastic.multiprocessing.errors import ChildFailedError
    from torch.distributed.launcher.api import elastic_launch

    # The ranks set their own torch threads (runner.rank_config); this also keeps torchrun's banner
    # about OMP_NUM_THREADS off the console.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _quiet_torchrun_logs()
    # torchrun --standalone: a c10d rendezvous on a free local port. The verb's own arguments are
    # added after parsing (torchrun's parser would take --nproc for its --nproc-per-node).
    args = torchrun.parse_args(["--rdzv-backend=c10d", "--rdzv-endpoint=localhost:0", f"--rdzv-id={uuid.uuid4()}",
                                f"--nproc-per-node={nproc}", "--max-restarts=0",
                                f"--shutdown-timeout={SHUTDOWN_TIMEOUT_S}", "-m", "smsl_train.cli"])
    config, command, command_args = torchrun.config_from_args(args)
    try:
        elastic_launch(config=config, entrypoint=command)(*command_args, *argv)
    except ChildFailedError as exc:
        rank, failure = first_cause(exc.failures)
        if failure.exitcode in (2, 130):  # bad input, or interrupted: the ranks have said so in one line
            return failure.exitcode
        how = (f"was killed by {failure.signal_name()}" if failure.exitcode < 0
               else f"exited with status {failure.exitcode}")
        print(f"smsl-train: error: rank {rank} of {nproc} {how}; the other ranks were stopped", file=sys.stderr)
        return failure.exitcode if failure.exitcode > 0 else 1
    except SignalException as exc:
        print(f"smsl-train: stopped by {signal.Signals(exc.sigval).name}", file=sys.stderr)
        return 130
    return 0


def first_cause(failures: dict) -> tuple[int, object]:
    """The failed rank that caused the others to stop: the lowest rank that neither ended with
    PEER_LOST_EXIT (it lost a peer) nor by SIGTERM (torchrun stops the remaining ranks with it; a
    SIGTERM sent to a rank by anyone else stops the run cleanly), else the lowest rank."""
    followers = (PEER_LOST_EXIT, -signal.SIGTERM)
    causes = {r: f for r, f in failures.items() if f.exitcode not in followers} or failures
    rank = min(causes)
    return rank, causes[rank]


def _quiet_torchrun_logs() -> None:
    """torchrun logs each failure with a traceback table and the shutdown steps; the launcher's
    one line says what matters (run torchrun itself to see them)."""
    import torch.distributed.elastic  # noqa: F401 (creates its loggers)

    for name in list(logging.root.manager.loggerDict):
        if name.startswith(("torch.distributed.elastic", "torch.distributed.run", "torch.distributed.launcher")):
            logging.getLogger(name).setLevel(logging.CRITICAL)
