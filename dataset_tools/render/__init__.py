"""Pictures of clips: joint-angle plots (``plot``), MuJoCo snapshots of the robot playing a clip
(``preview``) and the kinematic playback both use (``playback``: a clip's joint positions and base
orientation as MuJoCo qpos, standing on the ground)."""
