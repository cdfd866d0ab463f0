"""smsl dataset tools: sources (robot logs, video keypoints, motion capture, keyframes) -> expert clips.

The package root exports the clip API only; heavy imports stay in the modules that need them.
"""

import importlib

# Names -> the module that defines them, imported on first use (PEP 562), so that a module of the
# package (errors, the CLI's parsers) loads without numpy and mcap.
_EXPORTS = {"Clip": "clips.clip", "source_provenance": "clips.clip", "load_clip": "clips.mcap_io",
            "save_clip": "clips.mcap_io"}


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = ["Clip", "load_clip", "save_clip", "source_provenance"]
