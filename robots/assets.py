"""Locate robot description files inside installed packages (no vendored copies)."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from robots.errors import RobotDescriptionError

# Where cmeel wheels (example-robot-data, pin) put their share/ tree, relative to site-packages.
_CMEEL_SHARE = Path("cmeel.prefix") / "share"


def package_share_dir(package: str) -> Path:
    """Return ``<install prefix>/share/<package>`` of an installed cmeel wheel."""
    try:
        dist = importlib.metadata.distribution(package)
    except importlib.metadata.PackageNotFoundError:
        raise RobotDescriptionError(
            f"package '{package}' is not installed (pip install {package})"
        ) from None
    share = Path(str(dist.locate_file(_CMEEL_SHARE / package)))
    if not share.is_dir():
        raise RobotDescriptionError(f"package '{package}' has no data directory at {share}")
    return share


def resolve_file(package: str, relative: str, what: str) -> Path:
    """Path of ``relative`` inside ``package``'s share directory, which must exist."""
    path = package_share_dir(package) / relative
    if not path.exists():
        raise RobotDescriptionError(f"{what} missing: {path} (is '{package}' installed completely?)")
    return path
