"""Remote viewing: `ogrg trial --serve` serves the live recording (rerun's gRPC server and web viewer) and prints
the address; a rerun client on loopback receives the trial's entities.

The client is rerun's own (`rerun download` of the gRPC address streams what the server holds, then what
arrives, until the server goes away). The test waits on printed lines, never on a clock: the address line (the
server is up), the client's "Downloading" line (it is connecting), the offer to stop the server (the trials are
done); then Enter stops the server and the client saves what it received.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import urllib.request
import warnings
from pathlib import Path

import pytest

from ogrg_robot.errors import OgrgError
from ogrg_robot.record_serve import LiveServer
from ogrg_robot.replay import RecordingFile
from ogrg_robot.sim.scenes import DEMO_INSTRUCTION

BIN = Path(sys.executable).parent
ADDRESS = re.compile(r"\(on this PC: (rerun\+http://127\.0\.0\.1:(\d+)/proxy)\)")


def free_port_pair() -> int:
    """A port whose next one is free too (gRPC, web viewer)."""
    for _ in range(50):
        with socket.socket() as a:
            a.bind(("0.0.0.0", 0))
            port = a.getsockname()[1]
            with socket.socket() as b:
                try:
                    b.bind(("0.0.0.0", port + 1))
                except OSError:
                    continue
        return port
    raise RuntimeError("no two free ports in a row")


def read_until(stream, pattern: str | re.Pattern, seen: list[str]) -> re.Match:
    for line in stream:
        seen.append(line.rstrip("\n"))
        found = re.search(pattern, line)
        if found:
            return found
    raise AssertionError(f"no line matching {pattern!r}; got {seen}")


def entities_of(path: Path, recording_id: str) -> set[str]:
    """The entities of one recording in a file that may hold several (the live view's host recording too)."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
        (store,) = [s for s in reader.recordings() if s.recording_id == recording_id]
        return {chunk.entity_path for chunk in reader.stream(store=store)}


PLAN = 'name = "served"\n[[block]]\ninstructions = ["pass the sponge"]\nrepeats = 2\nscene = "demo"\n'
COMMANDS = {
    "trial": ["trial", "-i", DEMO_INSTRUCTION],
    "session": ["session", "run", "{plan}", "--yes"],  # the server outlives each trial: one for the session
}


@pytest.mark.slow
@pytest.mark.parametrize("command", COMMANDS)
def test_served_trials_reach_a_rerun_client_on_loopback(tmp_path, command):
    port = free_port_pair()
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    args = [a.format(plan=plan) for a in COMMANDS[command]]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1", "OGRG_DATA_DIR": str(tmp_path / "data")}
    run = subprocess.Popen([str(BIN / "ogrg"), *args, "--grounder", "oracle", "--grasp", "geometric", "--quiet",
                            "--serve", "--serve-port", str(port)],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    client = None
    seen: list[str] = []
    try:
        found = read_until(run.stdout, ADDRESS, seen)
        assert isinstance(found, re.Match) and int(found.group(2)) == port
        assert f"http://{socket.gethostname()}:{port + 1}/?url=rerun%2Bhttp%3A%2F%2F" in seen[-1]  # for a browser
        client = subprocess.Popen([str(BIN / "rerun"), "download", "-o", str(tmp_path / "got"), found.group(1)],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        read_until(client.stdout, "Downloading", [])
        read_until(run.stdout, "press Enter to stop", seen)  # all trials done, the server still up
        with urllib.request.urlopen(f"http://127.0.0.1:{port + 1}/", timeout=30) as page:  # the web viewer
            assert page.status == 200 and b"Rerun" in page.read()
        out, err = run.communicate("\n", timeout=120)
        assert run.returncode == 0, err
        assert "live view stopped" in out
        client_out, _ = client.communicate(timeout=120)  # the server is gone: the client saves what it got
        assert client.returncode == 0, client_out
    finally:
        for child in (run, client):
            if child is not None and child.poll() is None:
                child.kill()
                child.wait(timeout=30)
    recorded = [Path(m.group(1)) for line in seen if (m := re.match(r"^recording: (\S+\.rrd)", line))]
    assert len(recorded) == (1 if command == "trial" else 2), seen
    (received,) = (tmp_path / "got").glob("*.rrd")
    for path in recorded:
        trial_id = RecordingFile(path).recording_id
        got, wrote = entities_of(received, trial_id), entities_of(path, trial_id)
        assert {"/trial/verdict", "/world/camera/image/rgb", "/world/robot/joints/panda_joint1"} <= got
        assert got == wrote  # every entity the trial recorded reached the remote client


def test_a_taken_port_is_refused_in_one_line():
    with socket.socket() as busy:
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(OgrgError, match=f"port {port} is taken .* pick a free one with --serve-port"):
            LiveServer(port).start()
