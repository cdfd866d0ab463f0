"""A package's exported names imported on first use (PEP 562 module ``__getattr__``).

For a package whose ``__init__`` must stay light (no numpy, torch or MuJoCo at import) while still
exporting the classes its submodules define. Standard library only, for the same reason.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(namespace: dict, exports: dict[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the package whose ``globals()`` is ``namespace``: ``exports``
    maps each name to the submodule (relative to the package) that defines it. A name, once
    imported, is stored in the package namespace, so that later look-ups are plain attribute reads."""
    package = namespace["__name__"]

    def __getattr__(name: str):
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted([*namespace, *exports])

    return __getattr__, __dir__
