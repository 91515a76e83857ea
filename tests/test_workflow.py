"""The README's hardware-free workflow, run line by line as the separate processes a user starts."""

from __future__ import annotations

import json
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import assert_opens_anywhere

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX job control and signals")


def _workflow_lines() -> list[str]:
    text = README.read_text()
    section = text.split("## Try it without hardware", 1)[1]
    block = re.search(r"```sh\n(.*?)\n```", section, re.DOTALL)
    assert block, "README: the workflow section has no sh block"
    return [ln for ln in block.group(1).splitlines() if ln.strip()]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for_port(port: int, proc: subprocess.Popen[str], seconds: float = 30.0) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()[1]
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise AssertionError("the emulator did not listen")


@pytest.mark.slow
@pytest.mark.skipif(not README.exists(), reason="not in a checkout (the installed-wheel run)")
def test_readme_workflow_runs_as_written(tmp_path: Path) -> None:
    (tmp_path / "data").symlink_to(ROOT / "data")
    port = str(_free_port())
    ytgen = [sys.executable, "-m", "yterm_gen"]
    background: subprocess.Popen[str] | None = None
    try:
        for line in _workflow_lines():
            words = shlex.split(line.replace("7777", port))
            if words[0] == "sleep":
                # A person waits for the emulator's first line; the test waits for its port.
                assert background is not None
                _wait_for_port(int(port), background)
                continue
            if words[0] == "kill":
                assert words == ["kill", "-INT", "%1"] and background is not None
                background.send_signal(signal.SIGINT)
                _, err = background.communicate(timeout=120)
                assert background.returncode == 0, err
                # The emulator told what happened as it happened.
                for event in ("host connected", "program downloaded: ", "servos on: ABCDEF", "XQ #HOME in thread 0",
                              "XQ #RUN in thread 0", "motors off: ABCDEF"):
                    assert event in err, (event, err)
                background = None
                continue
            assert words[0] == ".venv/bin/ytgen", line
            argv = ytgen + words[1:]
            if argv[-1] == "&":
                background = subprocess.Popen(argv[:-1], cwd=tmp_path, stdout=subprocess.PIPE,
                                              stderr=subprocess.PIPE, text=True)
                continue
            done = subprocess.run(argv, check=False, cwd=tmp_path, capture_output=True, text=True, timeout=600)
            assert done.returncode == 0, f"{line}\n{done.stdout}\n{done.stderr}"
            assert "Traceback" not in done.stderr, done.stderr
    finally:
        if background is not None:
            background.kill()
            background.communicate()
    work = tmp_path / "work"
    # Every table a command wrote opens with plain pandas and numpy, with its provenance beside it.
    tables = sorted(work.rglob("*.csv"))
    names = {p.relative_to(work).as_posix() for p in tables}
    assert {"lane-change.csv", "legs.csv", "poses.csv", "sim/cwa_pose.csv", "sim/ssc_sensors.csv", "emu/truth.csv",
            "report/actuators.csv", "report/poses.csv", "report/head_motion.csv",
            "report/sensor_states.csv"} <= names, names
    for path in tables:
        assert_opens_anywhere(path)
        if not path.name.startswith("arrays"):
            assert path.with_name(path.name + "-metadata.json").is_file(), path
    sim = json.loads((work / "sim" / "summary.json").read_text())
    assert set(sim["algorithms"]) == {"cwa", "ssc"}
    assert (work / "sim" / "report.html").read_text().count("<img") >= 2
    assert json.loads((work / "home" / "run.json").read_text())["status"] == "done"
    record = json.loads((work / "run" / "run.json").read_text())
    assert record["status"] == "done" and not record["errors"]
    assert (work / "emu" / "daq.lvm").read_text().startswith("LabVIEW Measurement")
    report = json.loads((work / "report" / "summary.json").read_text())["runs"][0]
    toggles = json.loads((work / "build" / "lane-change.manifest.json").read_text())["sync"]["toggles"]
    assert report["alignment"]["matched"] == len(toggles) and report["alignment"]["missing"] == 0
    assert {"command", "kinematics", "imu"} <= set(report["indicators"])
    assert (work / "report" / "index.html").read_text().count("<img") >= 4
