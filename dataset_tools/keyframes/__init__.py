"""Keyframe source: gaits posed by hand in TOML files -> expert clips. ``source`` holds the file
format and its parser, ``interpolation`` the monotone cubic Hermite curves, ``synthesis`` the
motion of every frame, ``checks`` the Pinocchio checks and ``build`` the clips."""

from dataset_tools.keyframes.build import build_clips, convert_keyframes, keyframes_to_clip
from dataset_tools.keyframes.checks import KeyframeCheckConfig, support_distance
from dataset_tools.keyframes.source import KeyframeSource, load_keyframes

__all__ = [
    "KeyframeCheckConfig",
    "KeyframeSource",
    "build_clips",
    "convert_keyframes",
    "keyframes_to_clip",
    "load_keyframes",
    "support_distance",
]
