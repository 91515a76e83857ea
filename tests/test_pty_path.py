"""The full path over a real pseudo-terminal: compile, emulate, upload, verify, run, collect."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from yterm_gen.cli import main
from yterm_gen.emulator.protocol_ytsim import build_model
from yterm_gen.emulator.transport import PtyTransport, TcpTransport, serve_in_thread
from yterm_gen.resources import data_path

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")


def run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, result.output


@pytest.mark.slow
def test_combined_sequence_over_a_pty(tmp_path: Path) -> None:
    build = tmp_path / "build"
    code, text = run("compile", "-o", str(build))
    assert code == 0, text
    code, text = run("compile", "--homing", "-o", str(build))
    assert code == 0 and "home.dmc" in text, text
    transport = PtyTransport(build_model({}), speed=30.0)
    thread = serve_in_thread(transport)
    try:
        # The lab's procedure on a freshly powered card: home, then the motion.
        code, text = run("upload", str(build / "home.dmc"), "--port", transport.device)
        assert code == 0 and "downloaded and verified" in text, text
        code, text = run("run", str(build / "home.manifest.json"), "--port", transport.device, "-o",
                         str(tmp_path / "home"), "--yes")
        assert code == 0 and "done" in text, text
        code, text = run("upload", str(build / "combined.dmc"), "--port", transport.device)
        assert code == 0 and "downloaded and verified" in text, text
        out = tmp_path / "run"
        code, text = run("run", str(build / "combined.manifest.json"), "--port", transport.device, "-o", str(out),
                         "--yes")
        assert code == 0 and "done" in text, text
    finally:
        transport.stop()
        thread.join(2.0)
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "done" and not record["errors"]
    lines = (out / "card.log").read_text().splitlines()
    logged = [ln for ln in lines if "\tL " in ln]
    assert len(logged) > 100 and lines[-1].endswith("YTGEN DONE")
    assert json.loads((out / "manifest.json").read_text())["name"] == "combined"


def test_run_refuses_a_card_holding_another_program(tmp_path: Path) -> None:
    build = tmp_path / "build"
    assert run("compile", str(data_path("motions", "tm1.csv")), "-o", str(build))[0] == 0
    assert run("compile", str(data_path("motions", "tm2.csv")), "-o", str(build))[0] == 0
    transport = TcpTransport(build_model({"servo": "0"}), speed=30.0)
    thread = serve_in_thread(transport)
    port = f"socket://127.0.0.1:{transport.address[1]}"
    try:
        assert run("upload", str(build / "tm1.dmc"), "--port", port)[0] == 0
        code, text = run("run", str(build / "tm2.manifest.json"), "--port", port, "-o", str(tmp_path / "r"), "--yes")
        assert code == 1 and "verification failed" in text
        assert not (tmp_path / "r").exists()
        model = transport.model
        assert not model.threads and model.outputs == 0 and not model.output_log
        assert all(ax.commanded == 0.0 and not ax.profiling for ax in model.axes.values())
    finally:
        transport.stop()
        thread.join(2.0)


def test_emulate_follows_the_platform_and_card_it_is_given(tmp_path: Path) -> None:
    """ytgen emulate --platform and --card as a process: the registers of a parked card read the
    given platform's park, and the card reports the given profile's number of arrays."""
    import subprocess

    import serial

    plat = tmp_path / "plat.toml"
    plat.write_text(data_path("platforms", "colivri.toml").read_text().replace(
        "offset_counts = { value = [100000, 100000, 100000, 100000, 100000, 100000]",
        "offset_counts = { value = [123456, 123456, 123456, 123456, 123456, 123456]"))
    card = tmp_path / "card.toml"
    card.write_text(data_path("cards", "smc2000.toml").read_text().replace(
        "count = { value = 14,", "count = { value = 9,"))
    proc = subprocess.Popen([sys.executable, "-m", "yterm_gen", "emulate", "--tcp", "127.0.0.1:0", "--state", "parked",
                             "--platform", str(plat), "--card", str(card)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = proc.stdout.readline().strip()  # type: ignore[union-attr]
        assert url.startswith("socket://"), proc.stderr.read() if proc.stderr else url  # type: ignore[union-attr]
        link = serial.serial_for_url(url, timeout=5)
        link.write(b"TP\r")
        reply = link.read_until(b":")
        link.write(b"MG _DA\r")
        arrays = link.read_until(b":")
        link.close()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    # What a watcher would notice goes to standard error, with the card's time.
    assert re.search(r"\[ *\d+\.\d{3} s\] host connected from 127\.0\.0\.1:\d+", err), err
    assert "host disconnected" in err
    # Registers are defined a little off the nominal count, where the leg rests against its stop.
    positions = [float(v) for v in reply.decode().strip(" \r\n:").split(",")][:6]  # the six leg axes
    assert all(abs(v - 123456) < 500 for v in positions), reply
    assert float(arrays.decode().strip(" \r\n:")) == 9.0, arrays  # free arrays: the given profile's count
