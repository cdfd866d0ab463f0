"""smsl dataset tools: sources (robot logs, video keypoints, motion capture, keyframes) -> expert clips.

The package root exports the clip API only; heavy imports stay in the modules that need them.
"""

from dataset_tools.clips.clip import Clip, source_provenance
from dataset_tools.clips.mcap_io import load_clip, save_clip

__all__ = ["Clip", "load_clip", "save_clip", "source_provenance"]
