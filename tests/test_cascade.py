"""The platform model (servo axes, loads, direct kinematics) and the SSC's cascade loops on it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cueing.motion import thesis_motion_1
from cueing.simulator import SimulatorSetup, run_poses
from cueing.ssc import sensor_state_controller
from yterm_gen.card import default_card_path, load_card_profile
from yterm_gen.cli import main
from yterm_gen.cueing_config import load_params, load_vestibular
from yterm_gen.errors import InputError
from yterm_gen.platform import Platform
from yterm_gen.resources import data_path
from yterm_gen.servo.model import CardGains
from yterm_gen.servo.platform_sim import ServoPlatform

MODEL = load_vestibular("afferent-ym")
PROFILE = load_card_profile(default_card_path())


def test_platform_model_follows_a_smooth_trajectory_with_a_small_lag(platform: Platform) -> None:
    plant = ServoPlatform(platform, PROFILE, CardGains(12.9, 290.0), 0.01)
    t = np.arange(300) * 0.01
    poses = np.repeat(platform.geometry.home_pose[None], t.size, axis=0)
    poses[:, 0] += 0.05 * np.sin(2.0 * t) * np.minimum(1.0, t)
    poses[:, 4] += np.radians(3.0) * np.sin(1.5 * t) * np.minimum(1.0, t)
    actual = plant.respond(poses)
    err = np.abs(actual - poses)
    assert err[:, 0].max() < 6e-3 and err[:, 4].max() < np.radians(0.3)
    assert err[:, 0].max() > 1e-5  # a real loop: not a copy of the command
    assert np.abs(actual[0] - platform.geometry.home_pose).max() < 1e-4
    # A weaker loop lags more.
    soft = ServoPlatform(platform, PROFILE, CardGains(3.0, 70.0), 0.01).respond(poses)
    assert np.abs(soft - poses)[:, 0].max() > 1.5 * err[:, 0].max()
    again = ServoPlatform(platform, PROFILE, CardGains(12.9, 290.0), 0.01).respond(poses)
    assert again.tobytes() == actual.tobytes()


def test_platform_model_needs_a_cueing_period_of_a_servo_period_or_more(platform: Platform) -> None:
    with pytest.raises(InputError, match="shorter than the servo period"):
        ServoPlatform(platform, PROFILE, CardGains(12.9, 290.0), 0.0005)


@pytest.mark.slow
def test_cascade_closes_the_loop_on_the_platform_it_is_given(platform: Platform) -> None:
    setup = SimulatorSetup(platform.geometry.home_pose, platform.head_m, np.zeros(3))
    params, _ = load_params("ssc")
    motion = thesis_motion_1()
    split = sensor_state_controller(motion, params, setup, MODEL)
    stiff = sensor_state_controller(motion, params, setup, MODEL,
                                    ServoPlatform(platform, PROFILE, CardGains(12.9, 290.0), 0.01))
    soft = sensor_state_controller(motion, params, setup, MODEL,
                                   ServoPlatform(platform, PROFILE, CardGains(2.0, 40.0), 0.01))
    assert split.actual_poses is None
    assert stiff.algorithm == "ssc-cascade" and stiff.actual_poses is not None
    # A good servo barely changes the loop; a poor one changes the commands the loop produces.
    d_stiff = np.abs(run_poses(stiff, setup) - run_poses(split, setup)).max()
    d_soft = np.abs(run_poses(soft, setup) - run_poses(split, setup)).max()
    assert d_stiff < 2e-3 < d_soft or d_soft > 3 * d_stiff
    # The reported sensation is that of the reached poses, not of the commands.
    assert np.abs(stiff.s_sim - split.s_sim).max() > 0.0


@pytest.mark.slow
def test_simulate_cascade_and_platform_model(tmp_path: Path) -> None:
    out = tmp_path / "s"
    result = CliRunner().invoke(main, ["simulate", str(data_path("motions", "tm1.csv")), "-a", "cwa", "-a", "ssc",
                                       "-a", "ssc-cascade", "--platform-model", "--stroke-use", "0.6", "-o", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "summary.json").read_text())
    assert doc["platform_model"] is True
    assert set(doc["algorithms"]) == {"cwa", "ssc", "ssc-cascade"}
    for a in doc["algorithms"].values():
        assert a["tracking"]["peak_pose_error_m"] > 0
    page = (out / "report.html").read_text()
    assert "Platform model: commanded against reached poses" in page and "scored on the platform model" in page
    plain = tmp_path / "p"
    result = CliRunner().invoke(main, ["simulate", str(data_path("motions", "tm1.csv")), "-a", "cwa",
                                       "--stroke-use", "0.6", "-o", str(plain)])
    ideal = json.loads((plain / "summary.json").read_text())
    assert ideal["platform_model"] is False and ideal["algorithms"]["cwa"]["tracking"] is None
    # Same commanded trajectory, scored on the motion the platform makes of it.
    assert (plain / "cwa_pose.csv").read_text() == (out / "cwa_pose.csv").read_text()
    a = ideal["algorithms"]["cwa"]["indicators"]["otolith"]["x"]["mag"]["scaled"]
    b = doc["algorithms"]["cwa"]["indicators"]["otolith"]["x"]["mag"]["scaled"]
    assert a != b and abs(a - b) < 0.1 * a


@pytest.mark.slow
def test_predictive_plans_stay_within_what_the_drive_delivers(tmp_path: Path, platform: Platform) -> None:
    # The actuator's peak force rating is above what the DAC's full range gives through the
    # amplifier (as the servo model reads it): a plan that used the rating saturated the drive and
    # left its path by 77 mm. Planned against the drive, the platform tracks it within a few mm,
    # under the card's 5 mm error limit.
    from yterm_gen.cueing_run import SimulationConfig, drive_force_limit

    vm = MODEL
    config = SimulationConfig(100.0, vm, vm.margin_otolith, vm.margin_canal, "preset", np.zeros(3), np.zeros(3), 0.6)
    assert drive_force_limit(platform, config) < 0.7 * platform.actuator.force_peak_n
    out = tmp_path / "s"
    result = CliRunner().invoke(main, ["simulate", str(data_path("motions", "combined.csv")), "-a", "mpc",
                                       "--platform-model", "--stroke-use", "0.6", "-o", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "summary.json").read_text())
    assert doc["algorithms"]["mpc"]["tracking"]["peak_pose_error_m"] < 4e-3
