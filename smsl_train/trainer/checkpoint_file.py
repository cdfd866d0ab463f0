"""Reading a checkpoint file (``model_<it>.pt``) without running code from it.

``torch.load(weights_only=False)`` unpickles arbitrary objects: a checkpoint from someone else
could run any code when it is evaluated or resumed. Every checkpoint this trainer writes
(rsl-rl's runner dict with AMPPPO's additions: state dicts, optimiser states, replay / STA / ACSM
tensors, the generator state, ints, floats, bools, None, strings) holds only what torch's
weights-only unpickler allows by default, so the allow-list of extra globals is empty; a file
holding anything else (a class, a function call) is refused as unusable input.
"""

from __future__ import annotations

import pickle
import re
import zipfile
from pathlib import Path

from dataset_tools.files import InputError

# Globals allowed beyond torch's weights-only defaults (tensors, storages, dtypes, OrderedDict,
# torch.Size, builtin containers and scalars). Our checkpoints need none; a type added to a
# checkpoint later is named here, one by one, never a whole module.
EXTRA_SAFE_GLOBALS: tuple = ()

# How torch's weights-only unpickler names what it refuses (a class or function the file asks for).
_REFUSED = re.compile(r"Unsupported global: GLOBAL (\S+)|(Trying to \w+ .+?)(?:\.|$)", re.M)


def read_checkpoint(path: str | Path, map_location: str | None = "cpu") -> dict:
    """The checkpoint's dict, loaded with ``weights_only=True``. Raises InputError (naming the
    file) for a missing or unreadable file, one that holds anything outside the allow-list, or
    one that is not a training checkpoint (a dict with ``iter``)."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise InputError("checkpoint not found", path)
    try:
        with torch.serialization.safe_globals(list(EXTRA_SAFE_GLOBALS)):
            data = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        refused = _REFUSED.search(str(exc))
        if refused is None:  # not a pickle at all (a truncated or foreign file)
            detail = re.search(r"WeightsUnpickler error:\s*(.+)", str(exc))
            raise InputError(f"not a readable checkpoint ({detail.group(1) if detail else 'not a pickle'})",
                             path) from None
        what = f"'{refused.group(1)}'" if refused.group(1) else f"an object ({refused.group(2)})"
        raise InputError(f"refused: it holds {what}, not only tensors and plain values (loaded with "
                         "weights_only=True; a checkpoint written by smsl-train never does)", path) from None
    except (OSError, EOFError, RuntimeError, zipfile.BadZipFile, ValueError) as exc:
        raise InputError(f"not a readable checkpoint ({type(exc).__name__}: {_first_line(exc)})", path) from None
    if not isinstance(data, dict) or "iter" not in data or "actor_state_dict" not in data:
        raise InputError("not an SMSL training checkpoint (no 'iter' and 'actor_state_dict')", path)
    return data


def _first_line(exc: Exception) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


# What a checkpoint holds only for resuming the training: the replay of policy transitions and the
# STA buffer of states (9/10 of a `cpu`-size checkpoint's bytes).
RESUME_ONLY_KEYS = ("replay", "sta_buffer")


def write_weights_checkpoint(src: str | Path, dst: str | Path) -> Path:
    """Copy a checkpoint without its resume-only buffers: what ``play``, ``eval`` and ``export``
    read (networks, optimiser states, ACSM and the style weight) stays, so the copy is a few MB
    where the original is tens. ``resume`` from the copy starts with empty buffers, as a new run does."""
    import torch

    from dataset_tools.files import write_atomic

    data = {k: v for k, v in read_checkpoint(src).items() if k not in RESUME_ONLY_KEYS}
    data["resume_only_removed"] = list(RESUME_ONLY_KEYS)
    return write_atomic(Path(dst), lambda tmp: torch.save(data, tmp), suffix=".pt")
