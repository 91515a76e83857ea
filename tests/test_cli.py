from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from yterm_gen import __version__
from yterm_gen.cli import main
from yterm_gen.resources import data_path

EXAMPLE = data_path("motions", "example_poses.csv")


def run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, result.output


def test_version_and_help() -> None:
    code, out = run("--version")
    assert code == 0 and __version__ in out
    code, out = run("-h")
    assert code == 0 and "kinematics" in out and "platform" in out
    code, out = run("kinematics", "ik", "--help")
    assert code == 0 and "exit code 3" in out


def test_platform_show_json_has_the_contract_keys() -> None:
    code, out = run("platform", "show", "--json")
    assert code == 0
    fig = json.loads(out)
    assert np.asarray(fig["base_joints"]).shape == (6, 3)
    assert np.asarray(fig["top_joints"]).shape == (6, 3)
    assert fig["leg_min"] == pytest.approx(0.936) and fig["leg_max"] == pytest.approx(1.253)
    assert len(fig["home_pose"]) == 6
    assert fig["quantities"]["geometry.base_radius"]["status"] == "thesis"
    code, out = run("platform", "show")
    assert code == 0 and "806299" in out


def test_platform_workspace_json() -> None:
    code, out = run("platform", "workspace", "--json", "--samples", "2000")
    assert code == 0
    fig = json.loads(out)
    assert fig["ranges"]["z"]["max"] > 0.1 and fig["ranges"]["z"]["min"] < -0.1
    assert fig["sweep"]["feasible"] > 1000
    lo, hi = fig["overall_kg"]["static"]
    assert lo < hi and 0 < hi < 500


def test_ik_then_fk_round_trip(tmp_path: Path) -> None:
    lengths = tmp_path / "lengths.csv"
    code, out = run("kinematics", "ik", str(EXAMPLE), "-o", str(lengths))
    assert code == 0, out
    assert "worst case per actuator with the max passenger" in out
    rows = [line.split() for line in out.splitlines()[2:8]]
    assert [r[0] for r in rows] == ["1", "2", "3", "4", "5", "6"]
    assert all(0 < float(r[5]) < 1676 for r in rows)  # peak force below the peak rating
    table = pd.read_csv(lengths, comment="#")
    assert list(table.columns[:7]) == ["time (s)"] + [f"leg{i} (m)" for i in range(1, 7)]
    assert "leg6 (counts)" in table.columns and "leg1 margin (m)" in table.columns
    poses = tmp_path / "poses.csv"
    code, out = run("kinematics", "fk", str(lengths), "-o", str(poses))
    assert code == 0, out
    back = pd.read_csv(poses, comment="#").to_numpy()
    ref = pd.read_csv(EXAMPLE, comment="#").to_numpy()
    np.testing.assert_allclose(back[:, :7], ref, atol=2e-8)
    # Counts only: same poses to the encoder floor.
    counts = table[["time (s)"] + [f"leg{i} (counts)" for i in range(1, 7)]]
    counts_file = tmp_path / "counts.csv"
    counts.to_csv(counts_file, index=False)
    code, out = run("kinematics", "fk", str(counts_file), "-o", str(poses))
    assert code == 0, out
    back = pd.read_csv(poses, comment="#").to_numpy()
    np.testing.assert_allclose(back[:, 1:4], ref[:, 1:4], atol=1e-5)


def test_outputs_are_deterministic(tmp_path: Path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert run("kinematics", "ik", str(EXAMPLE), "-o", str(a))[0] == 0
    assert run("kinematics", "ik", str(EXAMPLE), "-o", str(b))[0] == 0
    assert a.read_bytes() == b.read_bytes()


def _poses_file(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "poses.csv"
    p.write_text(text)
    return p


HEADER = "time (s),x (m),y (m),z (m),roll (rad),pitch (rad),yaw (rad)\n"


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (HEADER + "0,0,0,1.05,0,0,0\n0.1,0,0,abc,0,0,0\n", r"line 3: column 'z': 'abc' is not a number"),
        (HEADER + "0,0,0,1.05,0,0,0\n0.1,0,0,1.05,0,0\n", r"line 3: expected 7 values, found 6"),
        (HEADER + "0,0,0,1.05,0,0,0\n0,0,0,1.05,0,0,0\n", r"line 3: time 0 s repeats"),
        (HEADER + "0.2,0,0,1.05,0,0,0\n0.1,0,0,1.05,0,0,0\n", r"line 3: time 0.1 s goes backwards"),
        (HEADER + "0,0,0,1.05,0,0,nan\n", r"line 2: column 'yaw': value 'nan' is not finite"),
        ("time (s),x (m),y (m),z (m),roll (rad),pitch (rad)\n0,0,0,1.05,0,0\n", r"missing column 'yaw \(rad\)'"),
        ("time (s),x (m),y (m),z (m),roll (rad),pitch (rad),yaw (kg)\n0,0,0,1.05,0,0,0\n", r"'yaw \(kg\)' has a unit"),
        (HEADER + "0,0,0,1050,0,0,0\n", r"column 'z' = 1050"),
        ("x,y\n1,2\n", r"column header 'x' must be 'name \(unit\)'"),
        ("# only a comment\n", r"no header line"),
        (HEADER, r"no data rows"),
    ],
)
def test_bad_pose_files_get_one_line_and_nothing_written(tmp_path: Path, body: str, message: str) -> None:
    out = tmp_path / "out.csv"
    code, text = run("kinematics", "ik", str(_poses_file(tmp_path, body)), "-o", str(out))
    assert code == 1
    assert text.startswith("Error: ") and text.count("\n") == 1
    assert re.search(message, text), text
    assert "Traceback" not in text
    assert not out.exists()


def test_out_of_stroke_pose_is_refused_with_exit_3(tmp_path: Path) -> None:
    body = HEADER + "".join(f"{k * 0.01:.2f},0,0,{1.05 + 0.002 * k:.4f},0,0,0\n" for k in range(100))
    out = tmp_path / "out.csv"
    code, text = run("kinematics", "ik", str(_poses_file(tmp_path, body)), "-o", str(out))
    assert code == 3
    assert "stroke (too long) limit exceeded on leg" in text and "t = 0.780 s" in text and "line 80" in text
    assert "against a limit of 1.243 m" in text
    assert not out.exists()


def test_pose_in_degrees_and_mm_is_accepted(tmp_path: Path) -> None:
    body = "time (s),x (mm),y (mm),z (mm),roll (deg),pitch (deg),yaw (deg)\n" + "".join(
        f"{k * 0.01:.2f},0,0,1050.2636,{k * 0.01:.3f},0,0\n" for k in range(50))
    out = tmp_path / "out.csv"
    code, text = run("kinematics", "ik", str(_poses_file(tmp_path, body)), "-o", str(out))
    assert code == 0, text


def test_module_entry_point() -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "yterm_gen", "--version"], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0 and __version__ in proc.stdout


def test_help_imports_no_numpy() -> None:
    """``ytgen --help`` answers without the numerical stack: commands import what they use when
    they run (its time is in benchmarks/cli.py)."""
    code = "import sys, yterm_gen.cli; print(sorted(m for m in ('numpy', 'scipy', 'kinematics') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]", proc.stdout
