"""``ytgen platform`` and ``ytgen kinematics``: the platform file and its kinematics."""

from __future__ import annotations

import json
from pathlib import Path

import click

from yterm_gen.cli.base import (
    MOTION,
    YtgenGroup,
    _load,
    _output_option,
    _platform_option,
    main,
)
from yterm_gen.errors import YtgenError


@main.group(cls=YtgenGroup)
def platform() -> None:
    """Inspect the platform model (geometry, limits, masses)."""


@platform.command("show")
@_platform_option
@click.option("--json", "as_json", is_flag=True, help="Print the full description as JSON.")
def platform_show(platform_path: Path | None, as_json: bool) -> None:
    """Print the platform and its derived figures.

    The JSON form holds base_joints and top_joints (6 x 3, metres, base frame and top-platform
    frame), leg_min, leg_max (metres), home_pose and every labelled quantity with its status.
    """
    from yterm_gen.trajectories import platform_figures

    fig = platform_figures(_load(platform_path))
    if as_json:
        click.echo(json.dumps(fig, indent=2, sort_keys=True))
        return
    d = fig["derived"]
    click.echo(f"platform {fig['name']}: {fig['description']}")
    click.echo(f"  file           {fig['file']}")
    click.echo(f"  legs           {fig['leg_min']:.4f} .. {fig['leg_max']:.4f} m "
               f"(usable {fig['leg_usable_min']:.4f} .. {fig['leg_usable_max']:.4f} m)")
    click.echo(f"  home pose      z = {fig['home_pose'][2]:.4f} m, legs {d['home_leg_lengths_m'][0]:.4f} m")
    click.echo(f"  shared joints  {', '.join(f'{a}+{b}' for a, b in fig['shared_top_joints'])}")
    click.echo(f"  encoder        {d['counts_per_m']:.1f} counts/m ({d['metres_per_count'] * 1e6:.4f} um/count); "
               f"usable stroke {d['usable_stroke_counts']:.0f} counts")
    click.echo(f"  leg speed max  {d['leg_speed_max_m_s']:.3f} m/s (rated {d['leg_speed_rated_m_s']:.3f} m/s)")
    click.echo(f"  thrust         {d['thrust_at_rated_torque_n']:.0f} N rated, {d['thrust_at_peak_torque_n']:.0f} N peak "
               "torque (after screw efficiency)")
    click.echo(f"  Jacobian       cond {d['home_jacobian_condition']:.2f} at home, "
               f"{d['home_jacobian_condition_scaled']:.2f} scaled")
    masses = d["moving_mass_kg"]
    click.echo(f"  moving mass    {masses['min']:.0f} / {masses['nominal']:.0f} / {masses['max']:.0f} kg "
               "(lightest / nominal / heaviest passenger)")
    estimates = sorted(k for k, q in fig["quantities"].items() if q["status"] == "estimate")
    click.echo(f"  estimates      {len(estimates)} values are estimates: {', '.join(estimates)}")


@platform.command("workspace")
@_platform_option
@click.option("--samples", type=click.IntRange(100, 10_000_000), default=20000, show_default=True,
              help="Poses drawn for the load sweep.")
@click.option("--box-fraction", type=click.FloatRange(0.01, 1.0), default=0.25, show_default=True,
              help="Sweep box half-width per DOF as a fraction of its single-DOF range.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def platform_workspace(platform_path: Path | None, samples: int, box_fraction: float, as_json: bool) -> None:
    """Reachable range of each degree of freedom alone, and equivalent load per actuator.

    The equivalent inertial mass is the diagonal of the leg-space mass matrix (what one actuator
    accelerates when it alone moves); the static mass is the leg force at rest divided by g.
    """
    from yterm_gen.trajectories import workspace_figures

    fig = workspace_figures(_load(platform_path), samples=samples, box_fraction=box_fraction)
    if as_json:
        click.echo(json.dumps(fig, indent=2, sort_keys=True))
        return
    click.echo(f"single-DOF ranges from home ({fig['platform']}):")
    for name, r in fig["ranges"].items():
        if r["unit"] == "m":
            click.echo(f"  {name:<6} {r['min'] * 1000:8.1f} .. {r['max'] * 1000:7.1f} mm")
        else:
            click.echo(f"  {name:<6} {r['min'] * 57.29577951308232:8.2f} .. {r['max'] * 57.29577951308232:7.2f} deg")
    sw = fig["sweep"]
    click.echo(f"load per actuator over {sw['feasible']} feasible poses of {sw['samples_drawn']} drawn "
               f"(box {sw['box_fraction']:.0%} of each range):")
    ov = fig["overall_kg"]
    click.echo(f"  inertial equivalent mass {ov['inertial'][0]:.1f} .. {ov['inertial'][1]:.1f} kg "
               f"(+ {fig['reflected_motor_inertia_kg']:.1f} kg reflected motor inertia)")
    click.echo(f"  static load / g          {ov['static'][0]:.1f} .. {ov['static'][1]:.1f} kg "
               f"(legs in tension in {sw['legs_in_tension_fraction']:.1%} of leg-samples)")
    click.echo(f"  thesis estimate          {fig['thesis_kg'][0]:.0f} .. {fig['thesis_kg'][1]:.0f} kg")


@main.group(cls=YtgenGroup)
def kinematics() -> None:
    """Inverse and direct kinematics of pose and leg-length files."""


@kinematics.command("ik")
@click.argument("poses", type=MOTION)
@_output_option("Leg-length CSV to write.")
@_platform_option
@click.option("--passenger", type=click.Choice(["min", "nominal", "max"]), default="max", show_default=True,
              help="Passenger case for the force and torque checks.")
@click.option("--no-dynamics", is_flag=True, help="Skip the force and torque checks.")
@click.option("--card", "card_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Card profile, for its servo sample period (default data/cards/smc2000.toml).")
def kinematics_ik(poses: Path, output: Path, platform_path: Path | None, passenger: str, no_dynamics: bool,
                  card_path: Path | None) -> None:
    """Poses to leg lengths, encoder counts and stroke margins.

    POSES is a CSV with time (s), x (m), y (m), z (m), roll (rad), pitch (rad), yaw (rad)
    (mm and deg accepted), or a bundled one's name (example_poses). The checks are those of
    ytgen compile: stroke (with margin), joint angles and leg clearance at every sample of the
    file, then those and leg speed, acceleration, force and torque at every servo sample of the
    trajectory as the card plays it (ytgen docs conventions). The first violation is refused
    (exit code 3) naming line or time, actuator and value, and nothing is written.
    """
    from yterm_gen.card import default_card_path, load_card_profile
    from yterm_gen.trajectories import check_poses, ik_csv, read_poses, worst_case_lines

    plat = _load(platform_path)
    traj = read_poses(poses)
    profile = load_card_profile(card_path) if card_path is not None else load_card_profile(default_card_path())
    report, summary = check_poses(plat, traj, profile["servo.sample_period"], passenger=passenger,
                                  dynamics=not no_dynamics)
    ik_csv(plat, traj, report).write(output)
    worst = report.stroke_margin_m.min()
    click.echo(f"{traj.time_s.size} poses -> {output} (smallest stroke margin {worst * 1000:.1f} mm, "
               f"peak leg speed {summary.peak_speed_m_s.max():.3f} m/s); worst case per actuator"
               + ("" if no_dynamics else f" with the {passenger} passenger")
               + " as the card plays it (the figures ytgen compile checks):")
    for line in worst_case_lines(summary):
        click.echo("  " + line)


@kinematics.command("fk")
@click.argument("lengths", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@_output_option("Pose CSV to write.")
@_platform_option
@click.option("--cold", is_flag=True, help="Solve each sample from home instead of warm-starting.")
def kinematics_fk(lengths: Path, output: Path, platform_path: Path | None, cold: bool) -> None:
    """Leg lengths (or encoder counts) back to poses, with iterations and residual per sample.

    LENGTHS is a CSV with time (s) and leg1 (m) .. leg6 (m), or leg1 (counts) .. leg6 (counts).
    """
    from yterm_gen.trajectories import fk_csv, read_lengths, solve_fk

    plat = _load(platform_path)
    t, L, _ = read_lengths(lengths, plat)
    result = solve_fk(plat, t, L, cold=cold)
    if result.failures:
        import numpy as np

        k = int(np.flatnonzero(result.failed)[0])
        raise YtgenError(f"{lengths}: {result.failures} samples did not converge, are near-singular or jumped, the "
                         f"first at t = {t[k]:.4f} s (residual {result.residual_m[k]:.2e} m); nothing was written")
    fk_csv(plat, t, result).write(output)
    click.echo(f"{t.size} samples -> {output}: iterations max {result.iterations.max()}, "
               f"residual max {result.residual_m.max():.2e} m, failures {result.failures}")
