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

_UNSUPPORTED = re.compile(r"Unsupported global: GLOBAL (\S+)|Unsupported operand (\S+)|Trying to (?:call|load) (.+?)(?:\.|$)")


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
        raise InputError(f"refused: it holds {_what_was_refused(exc)}, not only tensors and plain values "
                         "(loaded with weights_only=True; a checkpoint written by smsl-train never does)",
                         path) from None
    except (OSError, EOFError, RuntimeError, zipfile.BadZipFile, ValueError) as exc:
        first = (str(exc).strip().splitlines() or [""])[0]
        raise InputError(f"not a readable checkpoint ({type(exc).__name__}: {first})", path) from None
    if not isinstance(data, dict) or "iter" not in data or "actor_state_dict" not in data:
        raise InputError("not an SMSL training checkpoint (no 'iter' and 'actor_state_dict')", path)
    return data


def _what_was_refused(exc: Exception) -> str:
    match = _UNSUPPORTED.search(str(exc))
    if match:
        return f"'{next(g for g in match.groups() if g)}'"
    return "an object torch's weights-only unpickler does not allow"
