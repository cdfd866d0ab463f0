"""smsl-train deploy against the master-board bridge itself (``--fake --control``), on loopback:
the bridge's motor channels reach the runtime through the shipped mapping file, and the PD lines
reach the board."""

from __future__ import annotations

import ast
import signal
import subprocess
import sys

from conftest import REPO

from smsl_train.cli import main as train_main

BRIDGE = REPO / "tools" / "solo8_masterboard_bridge.py"
MAPPING = REPO / "tools" / "solo8_masterboard_mapping.toml"


def test_deploy_drives_the_fake_bridge_in_control_mode(tmp_path, exported, capsys):
    # Port 0: the bridge binds a free port and names it on its first line (no port picked here
    # and freed again, which another process could take in between).
    bridge = subprocess.Popen([sys.executable, str(BRIDGE), "--fake", "--control", "127.0.0.1:0",
                               "--duration", "300", "--rate", "500", "--watchdog-ms", "200"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    schedule = tmp_path / "s.txt"
    schedule.write_text("quadruped:0.0:0.6\n")
    try:
        first = bridge.stdout.readline()  # the bridge's first line, or "" if it exited
        assert first.startswith("solo8_masterboard_bridge: listening on udp://127.0.0.1:"), first
        port = int(first.rsplit(":", 1)[1])
        rc = train_main(["deploy", str(exported), "--robot", f"udp://127.0.0.1:{port}", "--mapping", str(MAPPING),
                         "--schedule", str(schedule), "--startup-s", "0.2", "--connect-timeout", "1"])
    finally:
        bridge.send_signal(signal.SIGINT)
        _, err = bridge.communicate(timeout=60)
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "deploy: 55 cycles (startup 10, policy 20, damp 25)" in out
    received = ast.literal_eval(err.split("received ")[1].strip())
    assert received["pd"] == 30 and received["damp"] == 25 and received["hello"] >= 1
