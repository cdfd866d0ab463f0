"""From an exported policy to a robot: the deployment runtime (``smsl-train deploy``), its safety
layer, the control protocol shared with the master-board bridge, and a simulated robot behind
the same protocol (``smsl-train sim-robot``). See docs/deploy.md.

Modules: protocol (the control lines and the sensor line's control fields), observation (the
policy input from one robot's sensors, through the env's own observation code), safety (clamps,
rate limit, watchdog, tilt, start-up ramp), link (the UDP link to a robot), commands (keyboard,
schedule file, gamepad), runlog (the per-cycle MCAP), runtime (the 50 Hz loop), sim_robot, sweep.
"""
