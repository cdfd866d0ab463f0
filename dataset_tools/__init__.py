"""smsl dataset tools: sources (robot logs, video keypoints, motion capture, keyframes) -> expert clips.

The package root exports the clip API only; heavy imports stay in the modules that need them.
"""

from dataset_tools.lazy_import import lazy_exports

# Names -> the module that defines them, imported on first use (PEP 562), so that a module of the
# package (errors, the CLI's parsers) loads without numpy and mcap.
_EXPORTS = {"Clip": "clips.clip", "source_provenance": "clips.clip", "load_clip": "clips.mcap_io",
            "save_clip": "clips.mcap_io"}


__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)


__all__ = ["Clip", "load_clip", "save_clip", "source_provenance"]
