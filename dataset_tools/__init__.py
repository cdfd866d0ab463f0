"""smsl dataset tools: sources (robot logs, video keypoints, motion capture, keyframes) -> expert clips.

The package root exports the clip API only; heavy imports stay in the modules that need them.
"""
