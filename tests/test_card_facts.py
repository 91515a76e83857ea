"""Compiled programs on emulated cards whose open facts differ from the bundled profile's.

The compiler reads the bundled profile; the emulator is given another card. A program that works
only when both share an assumption fails here.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_on_emulator

from yterm_gen.analysis.readers import read_card_log
from yterm_gen.platform import load_platform
from yterm_gen.resources import default_platform_path


@pytest.fixture(scope="module")
def sinking(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """A heave 60 mm down and back over 6 s: every leg below neutral, so every position is negative."""
    t = np.arange(0.0, 6.0001, 0.01)
    w = np.sin(np.pi * t / 6.0) ** 2
    z = 1.0502636 - 0.06 * w
    rows = "".join(f"{ti:.2f},0,0,{zi:.9f},0,0,0\n" for ti, zi in zip(t, z, strict=True))
    path = tmp_path_factory.mktemp("sink") / "sink.csv"
    path.write_text("time (s),x (m),y (m),z (m),roll (rad),pitch (rad),yaw (rad)\n" + rows)
    return path


def _log(tmp_path, c, manifest):  # type: ignore[no-untyped-def]
    path = tmp_path / "card.log"
    path.write_bytes(bytes(c.unsolicited))
    return read_card_log(path, manifest["logging"]["columns"])


@pytest.mark.parametrize("sign_space", [True, False])
def test_log_of_a_run_with_every_leg_negative_parses_completely(sinking, tmp_path, sign_space: bool) -> None:  # type: ignore[no-untyped-def]
    _model, c, res = run_on_emulator(str(sinking), facts={"format.sign_space": sign_space})
    log = _log(tmp_path, c, res.manifest)
    text = bytes(c.unsolicited).decode("ascii")
    lines = [ln for ln in text.splitlines() if ln.startswith("L")]
    assert log.corrupted == 0 and len(log.card_ticks) == len(lines) > 30
    pos = log.values[:, :6]
    assert (pos < -10_000).all(axis=1).sum() > len(lines) / 3  # legs well below neutral
    # Torque in volts to 0.1 mV: fractional values within the DAC's +-10 V.
    torque = log.values[:, 12:]
    assert np.abs(torque).max() < 10.0 and np.any(np.abs(torque - np.round(torque)) > 1e-3)
    # The time column counts servo samples from the log's start.
    assert np.all(np.diff(log.card_ticks) > 0) and log.card_ticks[0] < 200


@pytest.mark.parametrize("facts", [{"behaviour.bg_in_contour": False}, {"behaviour.bg_in_contour": True},
                                   {"behaviour.redimension": "refuse"}])
def test_contour_exit_and_return_whatever_the_motion_flags_say(sinking, facts) -> None:  # type: ignore[no-untyped-def]
    model, _c, res = run_on_emulator(str(sinking), facts=facts)
    model.tick(0.3)  # the logger ends at its next turn
    # Back at neutral, servo on, no error; thread 0 stays parked, the logger has ended.
    assert not model.errors and sorted(model.threads) == [0]
    neutral = res.manifest["moves"]["neutral_counts"]
    assert all(model.axes[a].servo_on for a in "ABCDEF")
    np.testing.assert_allclose([model.axes[a].commanded for a in "ABCDEF"], neutral)
    assert not model.cw_msb and not model.cw_drop  # CW 2,0 restored


def test_contour_plays_at_the_true_sample_period_within_the_limits() -> None:
    model, _c, res = run_on_emulator("combined.csv")
    m = res.manifest
    assert m["card_profile"]["sample_period_s"] == model.dt == pytest.approx(976.5625e-6)
    samples = np.array([s for s, _, _ in model.truth])
    cmd = np.array([cm for _, cm, _ in model.truth])
    start = model.contour_start_sample
    # The commanded positions at the segment boundaries are the manifest's, sample for sample
    # (the truth row of sample s holds the command after it; the contour starts at `start`).
    bounds = np.array(m["contour"]["segment_start_samples"] + [m["contour"]["end_sample"]])
    rows = np.searchsorted(samples, start - 1 + bounds)
    np.testing.assert_allclose(cmd[rows] - cmd[rows[0]], np.array(m["contour"]["boundary_counts"])
                               - m["contour"]["boundary_counts"][0], atol=1e-6)
    # Leg speed of what the card commands, per true sample, within the motor's limit.
    plat = load_platform(default_platform_path())
    speed = np.abs(np.diff(cmd, axis=0)) / model.dt * plat.encoder.metres_per_count
    assert speed.max() <= plat.actuator.speed_max_m_s


def test_a_fault_after_the_run_is_still_reported() -> None:
    model, c, _res = run_on_emulator("tm1.csv")
    assert 0 in model.threads  # parked, so automatic subroutines still run on this generation
    c.unsolicited.clear()
    c.send("ER 1,1,1,1,1,1")  # the holding error of a loaded leg is more than a count
    for _ in range(20):
        model.tick(0.05)
        c.poll(0.0)
    assert b"YTGEN POSERR" in bytes(c.unsolicited)


@pytest.mark.parametrize(("state", "motor_off"), [("power-up", 1.0), ("homed", 0.0)])
def test_emulate_command_starts_in_the_state_asked(state: str, motor_off: float) -> None:
    import subprocess
    import sys

    from yterm_gen.link.client import CardClient

    proc = subprocess.Popen([sys.executable, "-m", "yterm_gen", "emulate", "--tcp", "127.0.0.1:0", "--state", state],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = proc.stdout.readline().strip()  # type: ignore[union-attr]
        assert url.startswith("socket://"), proc.stderr.read() if proc.stderr else url  # type: ignore[union-attr]
        with CardClient(url, timeout=3.0) as c:
            # The register reads 0 where the legs were (homed: it sags a little under the load it holds).
            assert abs(c.query_number("MG _TPA")) < (1 if state == "power-up" else 1000)
            assert c.query_number("MG _MOA") == motor_off
            assert c.send_raw("MG 5{F3.0}") == [" 005"]
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
