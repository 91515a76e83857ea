"""``ytgen score``: a trajectory made elsewhere, scored as simulate scores its own, run as the
user runs it."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from yterm_gen import api


def _ytgen(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "yterm_gen", *map(str, args)], capture_output=True, text=True,
                          timeout=600, check=False)


@pytest.fixture(scope="module")
def lane_change(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    sim = api.simulate("lane-change", ["ssc", "cwa"])
    sim.write(out / "sim", report=False)
    return out / "sim"


def test_score_gives_an_algorithms_own_poses_its_simulate_figures(lane_change: Path, tmp_path: Path) -> None:
    done = _ytgen("score", "lane-change", lane_change / "ssc_pose.csv", lane_change / "cwa_pose.csv",
                  "-o", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    doc = json.loads((tmp_path / "out" / "summary.json").read_text())
    sim = json.loads((lane_change / "summary.json").read_text())
    assert set(doc["algorithms"]) == {"ssc_pose", "cwa_pose"}
    for mine, theirs in (("ssc_pose", "ssc"), ("cwa_pose", "cwa")):
        assert doc["algorithms"][mine]["objective"] == pytest.approx(sim["algorithms"][theirs]["objective"], rel=5e-3)
        assert doc["algorithms"][mine]["peak_stroke_use"] == pytest.approx(sim["algorithms"][theirs]["peak_stroke_use"],
                                                                           rel=1e-3)
    assert doc["objective_comparison"][0]["baseline"] == "ssc_pose"
    assert doc["pose_files"]["cwa_pose"].endswith("cwa_pose.csv")
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert {"summary.json", "report.html", "ssc_pose_pose.csv", "ssc_pose_sensors.csv"} <= set(names)
    assert "ssc_pose" in done.stdout.splitlines()[1] and "J: 1 = as good as" in done.stdout
    # Deterministic: the same input, the same bytes.
    again = _ytgen("score", "lane-change", lane_change / "ssc_pose.csv", lane_change / "cwa_pose.csv",
                   "-o", tmp_path / "again")
    assert again.returncode == 0
    for name in names:
        assert (tmp_path / "again" / name).read_bytes() == (tmp_path / "out" / name).read_bytes(), name


def test_score_refuses_a_trajectory_outside_the_limits_naming_the_line(lane_change: Path, tmp_path: Path) -> None:
    lines = (lane_change / "ssc_pose.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("time"))
    k = head + 400  # a sample in the middle: z lifted 40 cm, beyond the stroke
    cells = lines[k].split(",")
    cells[3] = f"{float(cells[3]) + 0.4:.9f}"
    lines[k] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    done = _ytgen("score", "lane-change", bad, "-o", tmp_path / "out")
    assert done.returncode == 3 and "Traceback" not in done.stderr, done.stderr
    msg = done.stderr.strip().splitlines()[-1]


    line = int(re.search(r"bad\.csv: line (\d+): ", msg).group(1))  # type: ignore[union-attr]
    assert abs(line - (k + 1)) <= 2 and "limit exceeded on leg" in msg, msg  # the jump's rates fire a sample early
    assert not (tmp_path / "out").exists()


def test_score_refuses_a_trajectory_that_does_not_cover_the_motion(lane_change: Path, tmp_path: Path) -> None:
    lines = (lane_change / "ssc_pose.csv").read_text().splitlines()
    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[: len(lines) // 2]) + "\n")
    done = _ytgen("score", "lane-change", short, "-o", tmp_path / "out")
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "short.csv: the trajectory covers" in done.stderr and "give poses over the whole motion" in done.stderr
    assert not (tmp_path / "out").exists()


def test_score_in_the_api_keys_files_by_stem_made_unique(lane_change: Path) -> None:
    sim = api.score("lane-change", [lane_change / "ssc_pose.csv", lane_change / "ssc_pose.csv"])
    assert [r.name for r in sim.results] == ["ssc_pose", "ssc_pose-2"]
    a, b = (sim.summary["algorithms"][k]["objective"] for k in ("ssc_pose", "ssc_pose-2"))
    assert a == b
