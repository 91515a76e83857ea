"""The lab's own files and habits. What a spreadsheet writes: Excel's "CSV UTF-8" (a byte-order
mark), a locale CSV (';' between cells, decimal commas), each read as the plain CSV it stands for,
said in one line, compiling to the same program; a header that is wrong names what was found,
invisible characters shown. What ytgen writes opens for colleagues on a shared folder: the
permissions a plain open() gives under the user's umask."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from yterm_gen.resources import data_path

PLAIN = data_path("motions", "tm1.csv").read_text()


def _compile(path: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "yterm_gen", "compile", str(path), "-o", str(out)],
                          capture_output=True, text=True, timeout=300, check=False)


def _locale(text: str) -> str:
    return "\n".join(line.replace(",", ";").replace(".", ",") for line in text.splitlines()) + "\n"


@pytest.mark.slow
@pytest.mark.parametrize(("variant", "said"), [
    ("bom", None),
    ("locale", "read as ';'-separated with decimal commas"),
    ("bom+locale", "read as ';'-separated with decimal commas"),
])
def test_a_spreadsheets_csv_compiles_to_the_same_program(tmp_path: Path, variant: str, said: str | None) -> None:
    text = _locale(PLAIN) if "locale" in variant else PLAIN
    raw = ("\ufeff" if "bom" in variant else "") + text
    (tmp_path / "in").mkdir()
    (tmp_path / "plain").mkdir()
    (tmp_path / "in" / "tm1.csv").write_bytes(raw.encode("utf-8"))
    (tmp_path / "plain" / "tm1.csv").write_text(PLAIN)
    done = _compile(tmp_path / "in" / "tm1.csv", tmp_path / "out")
    plain = _compile(tmp_path / "plain" / "tm1.csv", tmp_path / "ref")
    assert done.returncode == 0 and plain.returncode == 0, done.stderr
    assert (tmp_path / "out" / "tm1.dmc").read_bytes() == (tmp_path / "ref" / "tm1.dmc").read_bytes()
    notes = [ln for ln in done.stderr.splitlines() if ln.startswith("note:")]
    if said is None:
        assert not notes, done.stderr
    else:
        assert len(notes) == 1 and said in notes[0] and "tm1.csv" in notes[0], done.stderr


def test_a_wrong_header_shows_its_invisible_characters(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("time (s)\u200b,f_x (m/s^2)\n0,0\n")  # a zero-width space after the unit
    done = _compile(path, tmp_path / "out")
    assert done.returncode == 1 and "Traceback" not in done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert "\\u200b" in line and "'name (unit)'" in line and "bad.csv: line 1" in line, line
    assert not (tmp_path / "out").exists()


def test_every_file_written_has_the_umasks_permissions(tmp_path: Path) -> None:
    """Under umask 002 (a group's shared folder) every file a command writes is 664, as a plain
    open() would make it; none is owner-only."""
    import os

    def run(*args: str) -> None:
        done = subprocess.run([sys.executable, "-m", "yterm_gen", *args], capture_output=True, text=True,
                              timeout=300, check=False, cwd=tmp_path, preexec_fn=lambda: os.umask(0o002))
        assert done.returncode == 0, done.stderr

    run("motion", "generate", "tm1", "-o", "m.csv")
    run("simulate", "m.csv", "-a", "ssc", "-o", "sim")
    run("kinematics", "ik", "example_poses", "-o", "legs.csv")
    run("compile", "m.csv", "-o", "build")
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(files) >= 12
    modes = {str(p.relative_to(tmp_path)): oct(p.stat().st_mode & 0o777) for p in files}
    assert set(modes.values()) == {"0o664"}, modes


def test_standard_output_holds_results_only(tmp_path: Path) -> None:
    """compile, upload and run as processes, standard error thrown away as a script would: what
    is left is each command's result line, and the line counts said match the files."""
    import re

    def run(*args: str) -> str:
        done = subprocess.run([sys.executable, "-m", "yterm_gen", *args], capture_output=True, text=True,
                              timeout=300, check=False)
        assert done.returncode == 0, done.stderr
        return done.stdout

    said = run("compile", "--homing", "-o", str(tmp_path / "b"))
    lines = (tmp_path / "b" / "home.dmc").read_bytes().count(b"\r")
    assert re.search(rf"\b{lines} lines;", said), (lines, said)
    emu = subprocess.Popen([sys.executable, "-m", "yterm_gen", "emulate", "--tcp", "127.0.0.1:0", "--speed", "20"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = (emu.stdout.readline() if emu.stdout else "").strip()
        out = run("upload", str(tmp_path / "b" / "home.dmc"), "--port", port)
        assert out.splitlines() == [f"home.dmc: {lines} lines downloaded and verified on {port}"], out
        out = run("run", str(tmp_path / "b" / "home.manifest.json"), "--port", port, "-o", str(tmp_path / "r"),
                  "--yes")
        assert len(out.splitlines()) == 1 and out.startswith("home: done,"), out
    finally:
        emu.terminate()
        emu.communicate(timeout=30)


def test_help_is_plain_text_and_names_documentation_the_package_holds() -> None:
    """Every command's --help: no reStructuredText markup, and every 'ytgen docs X' it names is a
    page that 'ytgen docs X' prints (from the installed package, not the checkout)."""
    import re

    from click.testing import CliRunner

    from yterm_gen.cli import main

    runner = CliRunner()
    commands = [[]]
    for name, cmd in main.commands.items():
        commands.append([name])
        commands += [[name, sub] for sub in getattr(cmd, "commands", {})]
    named: set[str] = set()
    for args in commands:
        text = runner.invoke(main, [*args, "--help"]).output
        assert "``" not in text and ":func:" not in text, (args, text)
        assert "docs/" not in text, (args, text)
        named |= set(re.findall(r"ytgen docs ([a-z-]+)", text))
    assert {"safety", "tune", "analyze"} <= named
    for page in sorted(named):
        done = subprocess.run([sys.executable, "-m", "yterm_gen", "docs", page], capture_output=True, text=True,
                              timeout=60, check=False)
        assert done.returncode == 0 and done.stdout.startswith("#"), (page, done.stderr)
    listing = subprocess.run([sys.executable, "-m", "yterm_gen", "docs"], capture_output=True, text=True, timeout=60,
                             check=False)
    assert listing.returncode == 0 and set(named) <= {ln.split()[0] for ln in listing.stdout.splitlines()}


def test_compile_says_what_matters_first_and_the_card_facts_once(tmp_path: Path) -> None:
    """A plain surge sine compiles with the default cueing scoring worse than standing still:
    compile says so first, with its J; the unmeasured card facts come once, in one line, with
    their list in the budget report."""
    import numpy as np

    t = np.arange(0.0, 20.0, 0.01)
    rows = "".join(f"{ti:.2f},{np.sin(2 * np.pi * 0.5 * ti):.6f},0,9.80665,0,0,0\n" for ti in t)
    path = tmp_path / "surge.csv"
    path.write_text("time (s),f_x (m/s^2),f_y (m/s^2),f_z (m/s^2),w_x (rad/s),w_y (rad/s),w_z (rad/s)\n" + rows)
    done = _compile(path, tmp_path / "out")
    assert done.returncode == 0, done.stderr
    warnings = [ln for ln in done.stderr.splitlines() if ln.startswith("warning:")]
    assert "cueing scores J = 1." in warnings[0] and "standing still" in warnings[0], warnings
    card = [w for w in warnings if "not measured on this card" in w]
    assert len(card) == 1 and warnings.index(card[0]) == len(warnings) - 1 > 0
    budget = (tmp_path / "out" / "surge.budget.txt").read_text()
    assert "not measured on this card (ytgen commission settles them): servo.sample_period" in budget
    # The bundled cueing on a bundled motion scores below 1: no such warning.
    done = _compile(data_path("motions", "tm1.csv"), tmp_path / "tm1")
    assert "standing still" not in done.stderr


@pytest.mark.slow
def test_simulate_and_analyze_name_the_same_quantities_alike(tmp_path: Path) -> None:
    """The sensor-states of the vehicle and of the planned platform motion carry the same column
    names in simulate's <algorithm>_sensors.csv and in analyze's sensor_states.csv."""
    import pandas as pd

    from yterm_gen import api

    api.simulate("tm1", ["ssc"]).write(tmp_path / "sim", report=False)
    api.run_emulated(api.compile_motion("tm1"), tmp_path / "run", daq=False)
    api.analyze(tmp_path / "run").write(tmp_path / "rep")
    sim = set(pd.read_csv(tmp_path / "sim" / "ssc_sensors.csv").columns)
    ana = set(pd.read_csv(tmp_path / "rep" / "sensor_states.csv").columns)
    assert sim <= ana and "oto_y reference (spikes/s)" in sim and "scc_z planned (spikes/s)" in sim, (sim, ana)


@pytest.mark.parametrize(("args", "message"), [
    (["docs", "nope"], "no documentation page 'nope'; the pages are: analyze"),
    (["analyze", ".", "--window", "9:5"], "--window: expected 0 <= A < B, got '9:5'"),
    (["analyze", ".", "--window", "nine"], "--window: expected A:B in seconds, such as 600:660, got 'nine'"),
])
def test_the_new_options_refuse_bad_input_in_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    done = subprocess.run([sys.executable, "-m", "yterm_gen", *args], capture_output=True, text=True, timeout=60,
                          check=False, cwd=tmp_path)
    assert done.returncode != 0 and "Traceback" not in done.stderr, done.stderr
    assert message in done.stderr, done.stderr
    assert not any(tmp_path.iterdir())  # nothing written
