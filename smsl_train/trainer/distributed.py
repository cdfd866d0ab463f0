"""Data-parallel training over processes (torch.distributed): which rank this process is, its
share of the run, and the reductions every rank must agree on.

torchrun (``smsl-train train --nproc N`` starts it; docs/distributed.md) starts one process per
rank with RANK, LOCAL_RANK, WORLD_SIZE and LOCAL_WORLD_SIZE in the environment. Each rank steps
its own environments (the config's total divided by the world size) with its own seed (seed +
rank); the networks start from rank 0's parameters and stay equal because every quantity that
changes them is averaged or summed over all ranks: PPO's gradients (rsl-rl), the discriminator's
gradients, every EmpiricalNormalization (rsl-rl reduces its batch moments), ACSM's per-skill
reward sums (acsm.py) and STA's threshold sums (sta.py). Outside a process group every function
here is the single-process case (no reduction), so the same code runs with and without torchrun.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass

from dataset_tools.files import InputError

# How long a collective waits for a rank that neither answers nor closes its connection (a hung
# process, a cut network). A dead process closes its sockets and its peers fail at once; this
# bounds the other case. Longer than any step between two collectives (a checkpoint write, a
# first JIT compilation), short against a run.
COLLECTIVE_TIMEOUT = datetime.timedelta(minutes=15)


# The exit status of a rank that ends because another one stopped: the launcher tells the rank
# that failed first (the cause) from those that followed it.
PEER_LOST_EXIT = 3


class PeerLost(RuntimeError):
    """Another rank stopped (died, was killed, lost its connection) during a collective: this rank
    ends too, with one line and PEER_LOST_EXIT (the CLI reads ``exit_status``), not as a bug."""

    exit_status = PEER_LOST_EXIT


@dataclass(frozen=True)
class RankInfo:
    rank: int = 0
    local_rank: int = 0
    world_size: int = 1
    local_world_size: int = 1

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the only one that writes logs, checkpoints and the run's config."""
        return self.rank == 0


def rank_info() -> RankInfo:
    """This process's place in the run, from torchrun's environment variables (none: one process)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return RankInfo(rank=int(os.environ.get("RANK", "0")), local_rank=int(os.environ.get("LOCAL_RANK", "0")),
                    world_size=world, local_world_size=int(os.environ.get("LOCAL_WORLD_SIZE", str(world))))


def backend_for(device: str) -> str:
    """NCCL between GPUs, gloo between CPU processes (NCCL has no CPU tensors)."""
    return "nccl" if str(device).startswith("cuda") else "gloo"


def rank_device(device: str, info: RankInfo) -> str:
    """The device of this rank: one GPU per local rank (``cuda`` -> ``cuda:<local_rank>``)."""
    if info.distributed and device == "cuda":
        return f"cuda:{info.local_rank}"
    return device


def envs_per_rank(total: int, world_size: int, option: str = "--nproc") -> int:
    """Each rank's share of ``total`` environments; the total must divide evenly (else one line, exit 2)."""
    if world_size < 1:
        raise InputError(f"must be at least 1, is {world_size}", option)
    if total % world_size:
        raise InputError(f"{world_size} processes do not divide the {total} environments (give a --num-envs that "
                         f"{world_size} divides, e.g. {max(world_size, total - total % world_size)})", option)
    return total // world_size


def threads_per_rank(threads: int, info: RankInfo) -> int:
    """A CPU rank's share of ``threads`` (the config's figure for the whole machine), at least 1."""
    return max(1, threads // max(1, info.local_world_size))


def init_process_group(device: str, info: RankInfo) -> None:
    """Join the run's process group (once; nothing to do for one process)."""
    import torch.distributed as dist

    if not info.distributed or dist.is_initialized():
        return
    if str(device).startswith("cuda"):
        import torch

        torch.cuda.set_device(torch.device(device))
    dist.init_process_group(backend=backend_for(device), rank=info.rank, world_size=info.world_size,
                            timeout=COLLECTIVE_TIMEOUT)


def is_initialized() -> bool:
    import torch.distributed as dist

    return dist.is_available() and dist.is_initialized()


def all_reduce_sum(tensor):
    """Sum ``tensor`` over all ranks, in place, and return it (no process group: unchanged). A CPU
    tensor goes through this rank's GPU where the group is NCCL's (NCCL reduces GPU memory only)."""
    if is_initialized():
        import torch
        import torch.distributed as dist

        if dist.get_backend() == "nccl" and tensor.device.type != "cuda":
            on_gpu = tensor.to(torch.device("cuda", torch.cuda.current_device()))
            dist.all_reduce(on_gpu, op=dist.ReduceOp.SUM)
            tensor.copy_(on_gpu)
        else:
            dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor


def any_rank(flag: bool, device: str = "cpu") -> bool:
    """Whether ``flag`` is true on any rank (a decision all ranks must take together)."""
    if not is_initialized():
        return flag
    import torch

    value = torch.tensor([1.0 if flag else 0.0], device=device)
    return bool(all_reduce_sum(value).item() > 0)


def is_peer_failure(exc: BaseException) -> bool:
    """Whether ``exc`` is a collective that failed because another rank went away."""
    import torch.distributed as dist

    if isinstance(exc, PeerLost):
        return True
    if isinstance(exc, getattr(dist, "DistError", ())):
        return True
    text = str(exc)
    return isinstance(exc, RuntimeError) and any(
        s in text for s in ("Connection closed by peer", "Connection reset by peer", "gloo", "NCCL")
    )


def destroy_process_group() -> None:
    if is_initialized():
        import torch.distributed as dist

        dist.destroy_process_group()
