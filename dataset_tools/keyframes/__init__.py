"""Keyframe source: gaits posed by hand in TOML files -> expert clips (``synthesis`` holds the
file format, the interpolation and the Pinocchio checks)."""

from dataset_tools.keyframes.synthesis import (
    KeyframeCheckConfig,
    KeyframeSource,
    build_clips,
    convert_keyframes,
    keyframes_to_clip,
    load_keyframes,
    support_distance,
)

__all__ = [
    "KeyframeCheckConfig",
    "KeyframeSource",
    "build_clips",
    "convert_keyframes",
    "keyframes_to_clip",
    "load_keyframes",
    "support_distance",
]
