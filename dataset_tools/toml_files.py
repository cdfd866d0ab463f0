"""Reading the TOML input files (maps, calibrations, thresholds) with one-line errors."""

from __future__ import annotations

import tomllib
from pathlib import Path

from dataset_tools.errors import InputError


def read_toml(path: str | Path, what: str) -> dict:
    """The parsed TOML document at ``path``. ``what`` names the kind of file in the errors:
    "<what> not found" or "not a readable <what> TOML (<reason>)", both naming the file."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{what} not found", path) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"not a readable {what} TOML ({exc})", path) from None
