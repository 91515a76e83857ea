"""The ``ytgen`` command line: thin click commands over the application modules.

Exit codes are listed once, in :mod:`yterm_gen.errors`: 0 ok, 1 bad input or failure, 2 usage,
3 refused for safety (a limit would be exceeded).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from yterm_gen import __version__
from yterm_gen.errors import YtgenError
from yterm_gen.resources import default_platform_path

if TYPE_CHECKING:
    from yterm_gen.platform import Platform

# Commands import what they use when they run (numpy, the kinematics, the compiler...), so that
# ``ytgen --help`` and a usage error answer at once.

#: Cueing algorithms (yterm_gen.simulate.ALGORITHM_NAMES describes them; a test keeps the two equal).
CUEING_ALGORITHMS = ("cwa", "ssc", "ssc-cascade", "mpc", "mpc-causal")


class _ErrorToLine(click.ClickException):
    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class YtgenGroup(click.Group):
    """Click group that turns the application's known errors into one line and an exit code."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except YtgenError as exc:
            raise _ErrorToLine(str(exc), exc.exit_code) from None
        except Exception as exc:
            import sys

            kinematics = sys.modules.get("kinematics.geometry")
            # A kinematics error can only come from a command that imported the kinematics.
            if kinematics is not None and isinstance(exc, kinematics.KinematicsError):
                raise _ErrorToLine(str(exc), 1) from None
            raise


def _platform_option(func: Any) -> Any:
    return click.option(
        "--platform", "platform_path", type=click.Path(exists=True, dir_okay=False, path_type=Path),
        default=None, help="Platform file (default: the bundled data/platforms/colivri.toml).",
    )(func)


def _servo_option(func: Any) -> Any:
    return click.option(
        "--servo", "servo_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
        help="Servo file written by ytgen identify: its amplifier gain, delay, friction and the card's gain "
             "scale replace the platform file's and card profile's estimates (docs/tune.md).",
    )(func)


def _parallel_options(func: Any) -> Any:
    func = click.option(
        "--scheduler", default=None, metavar="ADDRESS",
        help="Run the independent evaluations on this Dask distributed scheduler (host:port) instead of "
             "local processes; needs pip install 'ytgen[dask]' and workers that see the same input files.")(func)
    return click.option(
        "-j", "--jobs", type=click.IntRange(1, 512), default=None,
        help="Local processes for the independent evaluations  [default: every core]; 1 runs them in this "
             "process. The results are the same for any number.")(func)


def _load(platform_path: Path | None, servo_path: Path | None = None) -> Platform:
    from yterm_gen.platform import load_platform

    return load_platform(platform_path or default_platform_path(), servo=servo_path)


class MotionPath(click.ParamType):
    """A motion file, or the name of a bundled one (``tm1``, ``combined``, ...: ``ytgen motion list``)."""

    name = "motion"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Path:
        from yterm_gen.api import motion_path
        from yterm_gen.errors import InputError

        try:
            return motion_path(value)
        except InputError as exc:
            self.fail(str(exc), param, ctx)


MOTION = MotionPath()


def _deprecated(old: str, new: str, dest: str, **kwargs: Any) -> Any:
    """A renamed option's old spelling: still accepted for a release, hidden from --help, with a
    deprecation message on standard error when used."""

    def note(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        if value not in (None, (), False):
            click.echo(f"ytgen: {old} is deprecated and goes in the next release; use {new}", err=True)
        return value

    return click.option(old, dest, hidden=True, callback=note, **kwargs)


def _renamed(new_value: Any, old_value: Any, new: str, old: str) -> Any:
    """The value of a renamed option given under either spelling (not both)."""
    if old_value in (None, ()):
        return new_value
    if new_value not in (None, ()):
        raise click.UsageError(f"{old} is the old spelling of {new}: give one of them")
    return old_value


def _output_option(help_text: str) -> Any:
    return click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
                        help=help_text)


@click.group(cls=YtgenGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ytgen")
def main() -> None:
    """Compile, check and analyse Stewart-platform motion for the Yaskawa SMC-2000 card.

    Conventions (frames, units, CSV columns): docs/conventions.md. Exit codes: 0 success,
    1 bad input or failure, 2 usage error, 3 refused because a platform limit would be
    exceeded, 4 the program does not fit the card.
    """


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
def kinematics_ik(poses: Path, output: Path, platform_path: Path | None, passenger: str, no_dynamics: bool) -> None:
    """Poses to leg lengths, encoder counts and stroke margins.

    POSES is a CSV with time (s), x (m), y (m), z (m), roll (rad), pitch (rad), yaw (rad)
    (mm and deg accepted), or a bundled one's name (example_poses). Every sample is checked against stroke (with margin), leg speed and
    acceleration, joint angles, leg clearance, force and torque; the first violation is
    refused (exit code 3) naming time, actuator and value, and nothing is written.
    """
    from yterm_gen.trajectories import check_poses, ik_csv, read_poses, worst_case_lines

    plat = _load(platform_path)
    traj = read_poses(poses)
    report = check_poses(plat, traj, passenger=passenger, dynamics=not no_dynamics)
    ik_csv(plat, traj, report).write(output)
    worst = report.stroke_margin_m.min()
    click.echo(f"{traj.time_s.size} poses -> {output} (smallest stroke margin {worst * 1000:.1f} mm, "
               f"peak leg speed {abs(report.leg_speed_m_s).max():.3f} m/s); worst case per actuator"
               + ("" if no_dynamics else f" with the {passenger} passenger") + ":")
    for line in worst_case_lines(report, traj.time_s):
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


def _vector3(ctx: click.Context, param: click.Parameter, value: str) -> tuple[float, float, float]:
    import math

    try:
        parts = tuple(float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected three numbers x,y,z in metres, got {value!r}") from None
    if len(parts) != 3 or not all(math.isfinite(v) and abs(v) <= 5.0 for v in parts):
        raise click.BadParameter(f"expected three finite numbers x,y,z in metres, within 5 m, got {value!r}")
    return parts  # type: ignore[return-value]


@main.group(cls=YtgenGroup)
def motion() -> None:
    """Standard vehicle motions (the thesis's test motions and a small suite)."""


@motion.command("list")
def motion_list() -> None:
    """List the standard motions that ``ytgen motion generate`` writes."""
    from cueing.motion import STANDARD_MOTIONS

    for name, fn in STANDARD_MOTIONS.items():
        click.echo(f"{name:<14} {fn().description}")
    click.echo(f"{'long-drive':<14} synthetic 600 s drive for benchmarks (seed 0)")


@motion.command("generate")
@click.argument("name")
@_output_option("Vehicle motion CSV to write.")
@click.option("--rate", type=click.FloatRange(1.0, 10000.0), default=100.0, show_default=True,
              help="Sample rate [Hz].")
@click.option("--duration", type=click.FloatRange(10.0, 86400.0), default=None,
              help="For long-drive: its length [s] (default 600).")
def motion_generate(name: str, output: Path, rate: float, duration: float | None) -> None:
    """Write the standard motion NAME (see ``ytgen motion list``) as a vehicle motion CSV.

    Columns: time (s), f_x (m/s^2), f_y, f_z (specific force, +9.81 at rest) and w_x (rad/s),
    w_y, w_z, vehicle axes x forward, y left, z up.
    """
    from cueing.motion import STANDARD_MOTIONS, long_drive
    from yterm_gen.simulate import motion_csv

    if duration is not None and name != "long-drive":
        raise click.UsageError("--duration applies to long-drive only")
    if name == "long-drive":
        m = long_drive(duration_s=duration or 600.0, dt_s=1.0 / rate)
    elif name in STANDARD_MOTIONS:
        m = STANDARD_MOTIONS[name](dt_s=1.0 / rate)
    else:
        raise YtgenError(f"unknown motion '{name}'; choose one of {', '.join([*STANDARD_MOTIONS, 'long-drive'])}")
    motion_csv(m).write(output)
    click.echo(f"{m.name}: {m.time_s.size} samples, {m.duration_s:.2f} s -> {output}")


@main.command()
@click.argument("motion_file", metavar="MOTION", type=MOTION)
@click.option("-a", "--algorithm", "algorithms", type=click.Choice(list(CUEING_ALGORITHMS)), multiple=True,
              help="Algorithm to run (repeatable; the first is the comparison baseline): cwa (classical "
                   "washout), ssc (Sensor-State Controller, split loops), ssc-cascade (its loop closed on "
                   "the simulated servo axes), mpc (predictive, oracle), mpc-causal (predictive, current "
                   "motion held). Default: cwa, ssc.")
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output folder.")
@_platform_option
@click.option("--model", default="afferent-ym", show_default=True,
              help="Vestibular model: a bundled name (data/vestibular) or a TOML file.")
@click.option("--margins", type=click.Choice(["preset", "derived"]), default="preset", show_default=True,
              help="Acceptable margins: the model file's presets (the thesis's 0.9 and 4.001 spikes/s) "
                   "or derived from psychophysical thresholds through the model.")
@click.option("--rate", type=click.FloatRange(10.0, 2000.0), default=100.0, show_default=True,
              help="Cueing and evaluation rate [Hz].")
@click.option("--stroke-use", type=click.FloatRange(0.01, 1.0), default=None,
              help="Scale each algorithm's translational gain so that it uses this peak fraction of the "
                   "stroke (equal footing for comparisons).")
@click.option("--head-offset", default="0,0,0", callback=_vector3, show_default=True,
              help="Head relative to the motion's reference point, vehicle axes, x,y,z [m].")
@click.option("--rotation-centre", default="0,0,0", callback=_vector3, show_default=True,
              help="Point the platform rotates about, top-platform frame, x,y,z [m].")
@click.option("--cueing-params", "cueing_params", multiple=True,
              type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="Cueing parameter file (repeatable, one per algorithm; its 'algorithm' key says which: cwa, "
                   "ssc for ssc and ssc-cascade, mpc for mpc and mpc-causal). Default: data/cueing/<algorithm>.toml.")
@_deprecated("--cwa-params", "--cueing-params", "cwa_params", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@_deprecated("--ssc-params", "--cueing-params", "ssc_params", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@_deprecated("--mpc-params", "--cueing-params", "mpc_params", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--alpha", type=click.FloatRange(1.0, 100.0), default=2.0, show_default=True,
              help="Weight of false cues in MAG_TOTAL.")
@click.option("--beta", type=click.FloatRange(1.0, 100.0), default=2.0, show_default=True,
              help="Weight of false cues in VAR_TOTAL.")
@click.option("--platform-model", is_flag=True,
              help="Score every algorithm on the motion the simulated platform makes of its commanded poses "
                   "(servo axes with --gains, their loads, direct kinematics), as the thesis's Table 3.2.")
@click.option("--gains", "gains_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Servo gains of the platform model and of ssc-cascade (default data/gains/thesis.toml).")
@click.option("--eval-model", "eval_models", multiple=True,
              help="Also score every algorithm with this vestibular model (repeatable): cross-model "
                   "evaluation, in summary.json under cross_model and in the report.")
@_servo_option
@click.option("--no-report", is_flag=True, help="Leave out OUT/report.html (its figures take most of the time).")
@_parallel_options
def simulate(motion_file: Path, algorithms: tuple[str, ...], output: Path, platform_path: Path | None, model: str,
             margins: str, rate: float, stroke_use: float | None, head_offset: tuple[float, float, float],
             rotation_centre: tuple[float, float, float], cueing_params: tuple[Path, ...], cwa_params: Path | None,
             ssc_params: Path | None, mpc_params: Path | None, alpha: float, beta: float, platform_model: bool,
             gains_path: Path | None, eval_models: tuple[str, ...], servo_path: Path | None,
             no_report: bool, jobs: int | None, scheduler: str | None) -> None:
    """Run cueing algorithms on a vehicle motion and score them with the vestibular models.

    MOTION is a CSV with time (s), f_x, f_y, f_z (m/s^2 or g) and w_x, w_y, w_z (rad/s or
    deg/s), or a bundled motion's name (ytgen motion list). Writes OUT/summary.json (schema in docs/simulate.md), OUT/<algorithm>_pose.csv,
    OUT/<algorithm>_sensors.csv and OUT/report.html (not with --no-report), all at once or not at
    all, byte-identical for the same input; with a predictive algorithm its solve times go to
    OUT/timings.json. A trajectory that would leave the platform's limits is refused (exit code 3).
    The algorithms run side by side on --jobs processes (or a Dask --scheduler).
    """
    from yterm_gen import api
    from yterm_gen.progress import Progress
    from yterm_gen.simulate import terminal_table

    sim = api.simulate(
        motion_file, algorithms or ("cwa", "ssc"), model=model, margins=margins, rate_hz=rate, stroke_use=stroke_use,
        head_offset_m=head_offset, rotation_centre_m=rotation_centre,
        cueing_params=_params_files(cueing_params, {"cwa": cwa_params, "ssc": ssc_params, "mpc": mpc_params}),
        platform_model=platform_model, gains=gains_path, alpha=alpha, beta=beta, eval_models=eval_models,
        platform=platform_path, progress=Progress("simulate").update, servo=servo_path, jobs=jobs,
        scheduler=scheduler)
    sim.write(output, report=not no_report)
    doc, timings = sim.summary, sim.timings
    for w in doc["margin_warnings"]:
        click.echo(f"warning: {w}", err=True)
    for line in terminal_table(doc):
        click.echo(line)
    for name, t in (timings or {}).get("algorithms", {}).items():
        click.echo(f"{name}: QP solve {1e3 * t['solve_time_mean_s']:.1f} ms mean, {1e3 * t['solve_time_max_s']:.1f} ms "
                   f"max, {t['real_time_factor']:.2f}x real time (timings.json)")
    click.echo(f"-> {output}/summary.json" + ("" if no_report else ", report.html")
               + (", timings.json" if timings else ""))


def _log_option(ctx: click.Context, param: click.Parameter, value: str) -> tuple[tuple[str, ...], float]:
    from yterm_gen.compiler.plan import FIELDS

    if value in ("none", ""):
        return (), 0.0
    fields, _, period = value.partition("@")
    names = tuple(f.strip() for f in fields.split(",") if f.strip())
    bad = [f for f in names if f not in FIELDS]
    if bad or not period.endswith("ms"):
        raise click.BadParameter(f"expected FIELDS@PERIODms with fields from {', '.join(FIELDS)}, e.g. "
                                 f"pos,err@50ms, or none; got {value!r}")
    try:
        ms = float(period[:-2])
    except ValueError:
        raise click.BadParameter(f"period {period!r} is not a number of ms") from None
    if ms < 2:
        raise click.BadParameter("the logging period must be at least 2 ms")
    return names, ms / 1000.0


def _params_files(files: tuple[Path, ...], old: dict[str, Path | None]) -> dict[str, Path | None]:
    """Parameter files by the algorithm each names (its 'algorithm' key), merged with the
    deprecated per-algorithm options."""
    import tomllib

    out = dict(old)
    for path in files:
        try:
            algorithm = tomllib.loads(path.read_text(encoding="utf-8")).get("algorithm")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise YtgenError(f"{path}: not a readable TOML file ({exc})") from None
        if algorithm not in ("cwa", "ssc", "mpc"):
            raise YtgenError(f"{path}: key 'algorithm' is {algorithm!r}; expected \"cwa\", \"ssc\" or \"mpc\"")
        if out.get(algorithm) is not None:
            raise click.UsageError(f"two parameter files for {algorithm}: {out[algorithm]} and {path}")
        out[algorithm] = path
    return out


@main.command("compile")
@click.argument("motion_file", metavar="[MOTION]", required=False, type=MOTION)
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), default=Path("build"),
              show_default=True, help="Output folder.")
@_platform_option
@click.option("--card", "card_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Card profile (default data/cards/smc2000.toml).")
@click.option("--gains", "gains_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Gains file (default data/gains/thesis.toml: KP 12.9, KD 290).")
@click.option("--templates", "templates_dir", type=click.Path(exists=True, file_okay=False, path_type=Path),
              default=None, help="Program templates folder (default: the bundled templates/).")
@click.option("--algorithm", type=click.Choice(list(CUEING_ALGORITHMS)), default="ssc", show_default=True,
              help="Cueing algorithm for a vehicle motion input.")
@click.option("--cueing-params", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Parameter file of the cueing algorithm (default data/cueing/<algorithm>.toml; e.g. one "
                   "written by tune-cueing).")
@click.option("--stroke-use", type=click.FloatRange(0.01, 1.0), default=None,
              help="For a vehicle motion: scale the cueing's translational gain to this peak stroke use "
                   "(default: the parameter file's gain).")
@click.option("--segment-ms", type=click.FloatRange(1.0, 256.0), default=None,
              help="Fixed segment length [ms, a power of two]; default: adaptive segments within --tolerance.")
@click.option("--tolerance", type=click.FloatRange(0.5, 10000.0), default=8.0, show_default=True,
              help="Largest deviation of the contour from the 1 ms trajectory [counts] (adaptive segments); "
                   "8 counts keep the executed motion's otolith MAG and VAR within 1 % of unsegmented.")
@click.option("--log", "log_spec", default="pos,err,torque@150ms", show_default=True, callback=_log_option,
              help="Fields to log (pos, err, torque) and period, e.g. err@20ms, or none.")
@click.option("--log-strategy", type=click.Choice(["auto", "stream", "arrays", "record"]), default="auto",
              show_default=True, help="How to log: MG stream, thread into arrays, or the card's recorder.")
@click.option("--sync-bits", default="1,2", show_default=True,
              help="Output bits RUN,SYNC: RUN is high while the contour runs, SYNC toggles on the segment clock.")
@click.option("--sync-period", type=click.FloatRange(0.01, 60.0), default=0.5, show_default=True,
              help="Nominal period of the SYNC toggles [s].")
@click.option("--baud", type=click.IntRange(300, 1_000_000), default=None,
              help="Serial baud rate for the bandwidth budget (default: the card profile's).")
@click.option("--name", default=None, help="Base name of the outputs (default: the input's file name).")
@click.option("--data", "data_strategy", type=click.Choice(["auto", "inline", "arrays", "stream"]), default="auto",
              show_default=True, help="Where the contour data lives: inline CD lines, or arrays replayed by a loop "
              "(needs CD with array arguments, contour.array_arguments in the card profile). auto: inline if it fits.")
@click.option("--report", is_flag=True, help="For a vehicle motion, also write the cueing report as <name>.report.html.")
@click.option("--homing", is_flag=True, help="Compile the homing program instead of a motion (no MOTION): it "
              "defines every leg's register on its lower stop; see docs/safety.md.")
@click.option("--watchdog", "watchdog_s", type=click.FloatRange(0.5, 60.0), default=2.0, show_default=True,
              help="Card watchdog [s]: without a heartbeat from the host for this long the card stops and parks.")
@click.option("--identify", is_flag=True, help="Compile the commissioning excitation instead of a motion (no "
              "MOTION): identify-leg<N>.dmc for each of --legs, each moving one leg a few mm while the card "
              "records its position, error and torque; run them without a passenger, then ytgen identify "
              "(docs/tune.md).")
@click.option("--legs", "legs_spec", default="1,2,3,4,5,6", show_default=True,
              help="With --identify: the legs to excite.")
@_servo_option
def compile_cmd(motion_file: Path | None, output: Path, platform_path: Path | None, card_path: Path | None,
                gains_path: Path | None, templates_dir: Path | None, algorithm: str, cueing_params: Path | None,
                stroke_use: float | None,
                segment_ms: float | None, tolerance: float, log_spec: tuple[tuple[str, ...], float],
                log_strategy: str, sync_bits: str, sync_period: float, baud: int | None, name: str | None,
                data_strategy: str, report: bool, homing: bool, watchdog_s: float, identify: bool, legs_spec: str,
                servo_path: Path | None) -> None:
    """Compile a motion into an SMC-2000 program (YTerm command file) with manifest and budget.

    MOTION (a file, or a bundled motion's name) is recognised by its columns: a vehicle motion
    (f_x .. w_z; cueing runs first), a pose trajectory (x .. yaw) or leg lengths (leg1 .. leg6).
    Without MOTION the bundled thesis
    combined sequence is compiled. Writes BUILD/<name>.dmc (the program: upper case, CR line
    ends, no comments), <name>.annotated.txt (the same with comments, for review),
    <name>.manifest.json and <name>.budget.txt, all at once or not at all. Refuses with exit
    code 3 a motion beyond the platform's limits, and with exit code 4 a program that does not
    fit the card. With --homing, writes the homing program home.dmc (see docs/safety.md); with
    --identify, the excitation programs identify-leg<N>.* (see docs/tune.md).
    """
    from yterm_gen.card import default_card_path
    from yterm_gen.compiler.build import CompileOptions, compile_file, compile_homing
    from yterm_gen.compiler.gains import default_gains_path
    from yterm_gen.compiler.plan import LogRequest
    from yterm_gen.resources import data_path, resource_dir

    try:
        bits = [int(b) for b in sync_bits.split(",")]
        if len(bits) != 2:
            raise ValueError
    except ValueError:
        raise click.BadParameter(f"expected RUN,SYNC bit numbers such as 1,2, got {sync_bits!r}",
                                 param_hint="--sync-bits") from None
    fields, period = log_spec
    opts = CompileOptions(
        platform_path=platform_path or default_platform_path(),
        card_path=card_path or default_card_path(),
        gains_path=gains_path or default_gains_path(),
        templates_dir=templates_dir or resource_dir("templates"),
        algorithm=algorithm, cueing_params=cueing_params, stroke_use=stroke_use, segment_ms=segment_ms, tolerance_counts=tolerance,
        log=LogRequest(fields, period or 0.05, log_strategy if fields else "none"),
        bit_run=bits[0], bit_sync=bits[1], sync_period_s=sync_period, baud=baud, name=name, report=report,
        data_strategy=data_strategy, watchdog_s=watchdog_s, servo_path=servo_path,
    )
    if homing and motion_file is not None:
        raise click.UsageError("--homing compiles the homing program: give no MOTION")
    if identify:
        if motion_file is not None or homing:
            raise click.UsageError("--identify compiles the excitation programs: give no MOTION and no --homing")
        _compile_identify(opts, legs_spec, output)
        return
    source = motion_file or data_path("motions", "combined.csv")
    result = compile_homing(opts) if homing else compile_file(source, opts)
    result.write(output)
    for line in result.summary:
        click.echo(line)
    for w in result.warnings + result.card_warnings:
        click.echo(f"warning: {w}", err=True)
    written = [f"{result.name}.dmc"] + [f[len(result.name):] for f in result.files if f != f"{result.name}.dmc"]
    if report and result.report_html is not None:
        written.append(".report.html")
    click.echo(f"-> {output}/" + ", ".join(written))


def _compile_identify(opts: Any, legs_spec: str, output: Path) -> None:
    from yterm_gen.compiler.identify import compile_identify
    from yterm_gen.tables import staged_outputs

    try:
        legs = tuple(int(v) for v in legs_spec.split(","))
    except ValueError:
        raise click.BadParameter(f"expected leg numbers such as 1,2,3, got {legs_spec!r}", param_hint="--legs") from None
    if not legs or any(not 1 <= n <= 6 for n in legs) or len(set(legs)) != len(legs):
        raise click.BadParameter(f"expected distinct leg numbers 1 to 6, got {legs_spec!r}", param_hint="--legs")
    results = compile_identify(opts, legs)
    with staged_outputs(output) as stage:
        for result in results:
            for fname, content in result.files.items():
                (stage / fname).write_bytes(content)
    for result in results:
        for line in result.summary:
            click.echo(line)
    for w in results[0].card_warnings:
        click.echo(f"warning: {w}", err=True)
    click.echo(f"-> {output}/" + ", ".join(f"{r.name}.*" for r in results))


@main.command("identify")
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@_platform_option
@click.option("--card", "card_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Card profile (default data/cards/smc2000.toml).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Servo file to write (for --servo of compile, tune, emulate, simulate).")
def identify_cmd(runs: tuple[Path, ...], platform_path: Path | None, card_path: Path | None, output: Path) -> None:
    """Fit the actuator model from excitation runs (ytgen compile --identify, then ytgen run).

    RUNS are run folders (one per leg), or a folder holding them. For each leg: the card filter's
    gain scale (from the holds), the amplifier constant with its unit decided, the effective
    inertia, viscous and Coulomb friction and the loop delay (least squares on the torque
    balance, 95 % intervals, residuals). Writes the servo file (the median over the legs, status
    identified, and every leg's fit) all at once or not at all. Refuses a run without the
    recorded fields or with too little excitation, saying what is missing. See docs/tune.md.
    """
    from yterm_gen.card import default_card_path, load_card_profile
    from yterm_gen.errors import InputError
    from yterm_gen.servo.identify import identify, servo_document
    from yterm_gen.servo_file import servo_file_text
    from yterm_gen.tables import atomic_write

    folders: list[Path] = []
    for run in runs:
        if (run / "manifest.json").exists():
            folders.append(run)
        else:
            found = sorted(p.parent for p in run.glob("*/manifest.json"))
            if not found:
                raise InputError(f"{run}: neither a run folder (manifest.json) nor a folder of run folders")
            folders.extend(found)
    plat = _load(platform_path)
    profile = load_card_profile(card_path or default_card_path())
    result = identify(folders, plat, profile)
    doc = servo_document(result, plat, profile, folders)
    header = [f"ytgen {__version__} identify: actuator model of {plat.name} from {len(folders)} excitation run(s).",
              "Use it with --servo (compile, tune, emulate, simulate); docs/tune.md."]

    atomic_write(output, servo_file_text(doc, header))
    for line in result.lines:
        click.echo(line, err=line.startswith("warning: "))
    click.echo(f"-> {output}")


@main.command("check")
@click.argument("program", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--card", "card_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Card profile (default data/cards/smc2000.toml).")
@click.option("--strict", is_flag=True, help="Fail on warnings too.")
@click.option("--external-arrays", default="", help="Arrays dimensioned outside the program (comma-separated), "
              "e.g. the contour data arrays QT,QS,QA,... of the arrays strategy.")
def check_cmd(program: Path, card_path: Path | None, strict: bool, external_arrays: str) -> None:
    """Lint a program (ours or hand-written) against the card profile.

    Reports characters, case, line, label, variable and array limits, label definitions and
    references, backslashes, comments, commands outside the known set, arrays used before DM and
    expressions that rely on precedence the card does not have (it evaluates left to right).
    For a streamed program (its manifest beside it says so), also every record the host would
    send from its .contour.csv: the line's length and parse, DT and CD ranges, and the contour
    time each covers. Exit code 1 when there are errors (or warnings with --strict).
    """
    from yterm_gen.card import default_card_path, load_card_profile
    from yterm_gen.dmc.lint import lint

    profile = load_card_profile(card_path or default_card_path())
    try:
        text = program.read_bytes().decode("ascii")
    except UnicodeDecodeError as exc:
        raise YtgenError(f"{program}: byte {exc.start}: not ASCII; the card takes ASCII programs") from None
    if not text.strip():
        raise YtgenError(f"{program}: empty; there is no program to check")
    findings = lint(text, profile, tuple(a.strip() for a in external_arrays.split(",") if a.strip()))
    for f in findings:
        click.echo(f.format(str(program)))
    errors = sum(f.severity == "error" for f in findings)
    errors += _check_streamed(program, profile)
    warnings = len(findings) - errors
    click.echo(f"{program}: {errors} errors, {warnings} warnings against {profile.name}")
    if errors or (strict and warnings):
        raise YtgenError(f"{program}: does not pass the card check")


def _check_streamed(program: Path, profile: Any) -> int:
    """A streamed program's records (its manifest beside it says so): every line the host would
    send, checked; returns the number of problems."""
    from yterm_gen.link.feed import check_records, records_from_manifest

    path = program.with_name(program.stem + ".manifest.json")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return 0
    if manifest.get("contour", {}).get("data", {}).get("strategy") != "stream":
        return 0
    records = list(records_from_manifest(manifest, path.parent))
    problems = check_records(records, profile)
    data = manifest["contour"]["data"]
    for k, text in problems:
        click.echo(f"{path.parent / data['file']}:{k + 2}: error [feed] record {k}: {text}")
    click.echo(f"{data['file']}: {len(records)} streamed records, {len(problems)} problems")
    return len(problems)


@main.command("tune")
@click.option("--gains", "gains_spec", default="12.9,290", show_default=True,
              help="Card gains KP,KD to assess (and to start from).")
@click.option("--mass-range", default="10,80", show_default=True,
              help="Load mass per actuator MIN,MAX[,NOMINAL] [kg] (nominal defaults to the midpoint), or "
                   "'workspace' for the inertial self-mass over a sweep of the platform's workspace.")
@click.option("--gamma", type=click.FloatRange(1e-6, 10.0), default=0.014, show_default=True,
              help="Performance level: error energy over input energy up to 12.5 rad/s.")
@click.option("--search", is_flag=True, help="Search the PD gains that minimise gamma.")
@click.option("--weight", type=click.Choice(["exact", "thesis"]), default="exact", show_default=True,
              help="Uncertainty weight: the exact pointwise bound over the range, or the thesis's as printed.")
@click.option("--extra-delay", type=click.IntRange(0, 10), default=0, show_default=True,
              help="Extra samples of delay in the discrete check.")
@click.option("--hf-gain-max", type=click.FloatRange(0.001, 100.0), default=1.0, show_default=True,
              help="Noise limit for the search: controller gain at Nyquist [V per count].")
@_platform_option
@click.option("--card", "card_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Card profile (default data/cards/smc2000.toml).")
@_servo_option
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output folder.")
def tune_cmd(gains_spec: str, mass_range: str, gamma: float, search: bool, weight: str, extra_delay: int,
             hf_gain_max: float, platform_path: Path | None, card_path: Path | None, servo_path: Path | None,
             output: Path) -> None:
    """Robust PD tuning of the actuator loop (the thesis's chapter 2), in card units.

    Writes OUT/gains.toml (ready for ytgen compile --gains), OUT/summary.json and OUT/report.html
    (Bode plots of the thesis's Figures 2.4 and 2.5, time-domain check). Reports robust stability
    and performance in the pointwise and the thesis's conservative form, the smallest gamma, the
    discrete closed-loop pole radii, and the same for the other gain scale, the other uncertainty
    weight, one more sample of delay and the other reading of the amplifier gain.
    """
    from yterm_gen.card import default_card_path
    from yterm_gen.compiler.gains import default_gains_path, load_gains
    from yterm_gen.servo.model import CardGains
    from yterm_gen.servo.robust import LoadRange
    from yterm_gen.servo.tune import TuneRequest, run_tune, workspace_loads
    from yterm_gen.tables import staged_outputs

    try:
        kp, kd = (float(v) for v in gains_spec.split(","))
    except ValueError:
        raise click.BadParameter(f"expected KP,KD such as 12.9,290, got {gains_spec!r}", param_hint="--gains") from None
    import math

    if not (math.isfinite(kp) and math.isfinite(kd)) or kp <= 0 or kd < 0:
        raise click.BadParameter(f"KP must be a finite number > 0 and KD >= 0, got {gains_spec!r}", param_hint="--gains")
    from yterm_gen.servo_file import load_with_servo

    plat, profile = load_with_servo(platform_path or default_platform_path(), card_path or default_card_path(),
                                    servo_path)
    problem = CardGains(kp, kd).unit_problem(profile)
    if problem is not None:
        hint = "" if problem.kd is None else f"; give --gains {kp:g},{problem.kd:.4g}"
        raise click.BadParameter(problem.message + hint, param_hint="--gains")
    if mass_range == "workspace":
        loads = workspace_loads(plat)
    else:
        try:
            vals = [float(v) for v in mass_range.split(",")]
            if len(vals) not in (2, 3):
                raise ValueError("count")
            nominal = vals[2] if len(vals) == 3 else 0.5 * (vals[0] + vals[1])
            loads = LoadRange(vals[0], nominal, vals[1], "given on the command line")
        except ValueError as exc:
            msg = (str(exc) if "masses" in str(exc)
                   else f"expected MIN,MAX[,NOMINAL] in kg or 'workspace', got {mass_range!r}")
            raise click.BadParameter(msg, param_hint="--mass-range") from None
    req = TuneRequest(CardGains(kp, kd), loads, gamma, search, weight, extra_delay, hf_gain_max,
                      load_gains(default_gains_path()).error_limit_counts)
    from yterm_gen.progress import Progress

    out = run_tune(plat, profile, req, Progress("tune").update)
    with staged_outputs(output) as stage:
        for name in ("gains.toml", "summary.json", "report.html"):
            (stage / name).write_text(out[name])
    for line in out["lines"]:
        click.echo(line, err=line.startswith("warning: "))
    click.echo(f"-> {output}/gains.toml, summary.json, report.html")


def _port_option(func: Any) -> Any:
    func = click.option("--baud", type=click.IntRange(300, 1_000_000), default=None,
                        help="Baud rate (default: the card profile's).")(func)
    return click.option("--port", required=True,
                        help="Serial device (/dev/ttyS0, COM3) or pyserial URL (socket://HOST:PORT, ytsim://).")(func)


def _client(port: str, baud: int | None, timeout: float = 2.0) -> Any:
    from yterm_gen.card import default_card_path, load_card_profile
    from yterm_gen.link.client import CardClient

    profile = load_card_profile(default_card_path())
    return CardClient(port, baudrate=baud or profile["serial.baud"], rtscts=profile["serial.rtscts"],
                      timeout=timeout), profile


def _timeout_option(func: Any) -> Any:
    return click.option("--timeout", "reply_timeout", type=click.FloatRange(0.05, 60.0), default=2.0,
                        show_default=True, help="Deadline of each reply from the card [s]; output that keeps "
                        "coming does not extend it. After a timeout the link resynchronises before the next "
                        "command.")(func)


@main.command("emulate")
@click.option("--pty", "use_pty", is_flag=True, help="Serve on a pseudo-terminal and print its device path.")
@click.option("--tcp", "tcp", default=None, help="Serve on HOST:PORT (loopback), for socket:// clients.")
@click.option("--speed", type=click.FloatRange(0.01, 1000.0), default=1.0, show_default=True,
              help="Card seconds per wall second (1 = real time).")
@click.option("--no-servo", is_flag=True, help="Axes follow their command exactly (no servo model).")
@click.option("--state", type=click.Choice(["power-up", "parked"]), default="power-up", show_default=True,
              help="Start as the card powers up (registers 0, motors off, legs sunk onto their lower stops, no "
                   "program or variables), or parked (the same, with the registers reading what homing defines "
                   "at the stops). Either way, run the homing program before a motion (docs/safety.md).")
@click.option("--daq-out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="On exit, write the run's ground truth (truth.csv) and the DAQ file the lab's IMU and sync "
                   "line would have recorded (daq.lvm, per data/daq/colivri-sen.toml) into this folder.")
@_platform_option
@click.option("--card", "card_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Card profile the emulated card follows (default data/cards/smc2000.toml).")
@_servo_option
@click.option("--load", "load_kind", type=click.Choice(["dynamic", "static", "none"]), default="dynamic",
              show_default=True, help="Platform loads on the legs: inverse dynamics, the weight only, or none.")
@click.option("--passenger", type=click.Choice(["none", "min", "nominal", "max"]), default="nominal",
              show_default=True, help="Passenger case of the loads (none for a commissioning run).")
@click.option("--baud", type=click.IntRange(300, 1_000_000), default=None,
              help="Line rate both directions run at, scaled with --speed (default: the card profile's).")
def emulate_cmd(use_pty: bool, tcp: str | None, speed: float, no_servo: bool, state: str,
                daq_out: Path | None, platform_path: Path | None, card_path: Path | None,
                servo_path: Path | None, load_kind: str, passenger: str, baud: int | None) -> None:
    """Emulate the SMC-2000 (the bundled card profile and platform, or --card and --platform)
    until Ctrl-C or SIGTERM.

    With --daq-out, the card records its ground truth at every servo sample; on exit it writes
    DIR/truth.csv (true leg positions, poses, IMU motion) and DIR/daq.lvm (what the lab's DAQ
    would have recorded, sync line included), for ytgen analyze RUN/ --daq DIR/daq.lvm.

    The emulated card interprets the card language (the parser of ytgen check). It runs the six
    axes through the servo model with platform loads, and answers unknown commands with '?'.
    Standard output holds the device path or URL only; standard error tells, with the card's time,
    what a watcher of the card would notice: connections, downloads, threads started, servos on
    and off, stops, faults and their handlers.
    """
    from yterm_gen.emulator.protocol_ytsim import build_model
    from yterm_gen.emulator.transport import PtyTransport, TcpTransport

    if use_pty == (tcp is not None):
        raise click.UsageError("give exactly one of --pty or --tcp HOST:PORT")
    if daq_out is not None:
        from yterm_gen.tables import check_output_folder

        check_output_folder(daq_out)
    options = {"servo": "0" if no_servo else "1", "state": state, "load": load_kind, "passenger": passenger}
    if platform_path is not None:
        options["platform"] = str(platform_path)
    if card_path is not None:
        options["card"] = str(card_path)
    if servo_path is not None:
        options["servo_file"] = str(servo_path)
    model = build_model(options)
    model.on_event = lambda text: click.echo(text, err=True)
    if daq_out is not None:
        model.truth_every = 1
    baud = baud or int(model.profile["serial.baud"])
    if use_pty:
        transport: Any = PtyTransport(model, speed=speed, baud=baud)
        click.echo(transport.device, nl=True)
    else:
        host, _, port = (tcp or "").rpartition(":")
        try:
            transport = TcpTransport(model, host or "127.0.0.1", int(port), speed=speed, baud=baud)
        except (ValueError, OSError) as exc:
            raise YtgenError(f"--tcp {tcp}: cannot listen ({exc})") from None
        click.echo(f"socket://{transport.address[0]}:{transport.address[1]}")
    import signal

    def stop(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    with contextlib.suppress(KeyboardInterrupt):
        transport.serve()
    if daq_out is not None:
        _write_daq_out(model, daq_out, platform_path)


def _write_daq_out(model: Any, folder: Path, platform_path: Path | None) -> None:
    """The emulated run's ground truth and the DAQ file the lab would have recorded, into ``folder``."""
    from yterm_gen.emulator.daq import write_daq_files
    from yterm_gen.tables import staged_outputs

    with staged_outputs(folder) as stage:
        truth = write_daq_files(stage, model, _load(platform_path))
    click.echo(f"-> {folder}/truth.csv, daq.lvm ({truth.time_s.size} card samples)", err=True)


@main.command("upload")
@click.argument("program", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@_port_option
@_timeout_option
@click.option("--pause-ms", type=click.FloatRange(0.0, 1000.0), default=0.0, show_default=True,
              help="Pause after each line (for a card without working handshake, about 10 ms).")
def upload_cmd(program: Path, port: str, baud: int | None, reply_timeout: float, pause_ms: float) -> None:
    """Download PROGRAM with the motors off, and verify what the card holds.

    Upload cannot cause motion: it refuses while a motor is on and the platform is off its park
    (it turns motors off only on the park), halts the card's threads, watches the card's silence
    during the download and stops at the first byte it answers, and compares the card's listing
    with the file. See docs/safety.md.
    """
    from yterm_gen.link.upload import (
        companion_data,
        download_arrays,
        program_lines,
        read_contour_data,
        upload,
    )

    try:
        text = program.read_bytes().decode("ascii")
    except UnicodeDecodeError:
        raise YtgenError(f"{program}: not ASCII; the card takes ASCII programs") from None
    manifest_path = program.with_name(program.stem + ".manifest.json")
    axes, park = "ABCDEF", None
    if manifest_path.exists():
        from yterm_gen.link.run import load_manifest

        doc, _, _ = load_manifest(manifest_path)
        axes, park = "".join(doc["platform"]["card_axes"]), doc["park"]
    client, profile = _client(port, baud, reply_timeout)
    total = len(program_lines(text))
    with client, click.progressbar(length=total, label=f"download {program.name}", file=None) as bar:
        last = [0]

        def step(done: int, _total: int) -> None:
            bar.update(done - last[0])
            last[0] = done

        n = upload(client, text, threads=profile["program.threads"], pause_s=pause_ms / 1000.0, progress=step,
                   axes=axes, park=park)
        data = companion_data(program)
        if data is not None:
            names, cols = read_contour_data(data)
            download_arrays(client, names, cols, profile["program.line_chars"])
    click.echo(f"{program.name}: {n} lines downloaded and verified on {port}"
               + (f"; contour data {data.name} in arrays {', '.join(names)}, verified" if data is not None else ""))


@main.command("run")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@_port_option
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Run folder to write.")
@click.option("--yes", is_flag=True, help="Do not ask for confirmation before the platform moves.")
@_timeout_option
@click.option("--deadline", "deadline_s", type=click.FloatRange(1.0, 86400.0), default=None,
              help="Overall deadline of the run [s] (default: twice the expected duration plus 30 s); at it the "
                   "host stops the card.")
def run_cmd(manifest: Path, port: str, baud: int | None, output: Path, yes: bool, reply_timeout: float,
            deadline_s: float | None) -> None:
    """Run the program of MANIFEST (already uploaded) and collect its logs into a run folder.

    Checks that the card holds exactly that program and, for a motion, that the card is homed and
    the platform on its park. Asks for confirmation (a person may be on the platform). Turns the
    servos on (SH), starts the program, renews the card's watchdog, and writes RUN/card.log
    (every streamed line with a host timestamp), RUN/arrays.csv (recorded arrays, if any),
    RUN/manifest.json (with its side file, the cueing reference) and RUN/run.json. Ctrl-C, SIGTERM, SIGHUP, the deadline or a link error
    take the one fault stop (ST, then the program's controlled stop and descent to the park);
    what the card reports afterwards is recorded. Exit code 1 if the run did not complete.
    """
    from yterm_gen.link.run import (
        expected_duration,
        load_manifest,
        run_program,
        stop_signals,
        write_run_files,
    )
    from yterm_gen.tables import check_output_folder, staged_outputs

    doc, _, _ = load_manifest(manifest)
    check_output_folder(output)
    client, _ = _client(port, baud, reply_timeout)

    def confirm() -> bool:
        return yes or click.confirm(f"Start {doc['name']} ({expected_duration(doc):.1f} s of motion) now?",
                                    default=False)

    with client, click.progressbar(length=1000, label="run") as bar:
        state = [0]

        def progress(elapsed: float, expected: float) -> None:
            target = min(999, int(1000 * elapsed / max(expected, 1e-9)))
            if target > state[0]:
                bar.update(target - state[0])
                state[0] = target

        with stop_signals():
            result = run_program(client, manifest, confirm=confirm, progress=progress, timeout_s=deadline_s)
    from yterm_gen.manifest import side_files

    with staged_outputs(output) as stage:
        write_run_files(stage, result, manifest.read_text(), side_files(doc, manifest.parent, manifest))
    click.echo(f"{doc['name']}: {result['status']}, {result['run']['log_lines']} log lines -> {output}")
    if result["status"] != "done":
        stop = "; ".join(result["run"].get("stop", [])) or "no stop was needed"
        raise YtgenError(f"the run did not complete ({result['status']}): {stop}")


@main.command("probe")
@_port_option
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Card profile to write (use it with --card).")
def probe_cmd(port: str, baud: int | None, output: Path) -> None:
    """Read the card's firmware identification and free resources into a card profile.

    Only interrogations are sent; nothing is downloaded and nothing moves. Answered values are
    written with status "measured"; the rest keep the bundled profile's values and statuses.
    """
    from yterm_gen.card import default_card_path, load_card_profile
    from yterm_gen.link.probe import probe, profile_toml

    client, profile = _client(port, baud)
    with client:
        updated, report = probe(client, load_card_profile(default_card_path()), port,
                                baud or profile["serial.baud"])
    from yterm_gen.tables import atomic_write

    atomic_write(output, profile_toml(updated, report))
    click.echo(f"firmware: {report['firmware']}")
    for operand, value in report["answers"].items():
        click.echo(f"  {operand} = {value}")
    if report["refused"]:
        click.echo(f"  refused: {', '.join(report['refused'])}")
    click.echo(f"-> {output}")


@main.command("commission")
@_port_option
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Card profile to write (use it with --card); the report goes beside it as .report.txt.")
@click.option("--time-probe", "time_probe_s", type=click.FloatRange(1.0, 3600.0), default=60.0, show_default=True,
              help="Host seconds between the two TIME readings that measure the servo sample period.")
@click.option("--torque-axis", type=click.Choice(list("ABCDEFGH")), default="A", show_default=True,
              help="Axis whose torque is read to settle its unit (only if its motor is already on).")
def commission_cmd(port: str, baud: int | None, output: Path, time_probe_s: float, torque_axis: str) -> None:
    """Settle the card profile's open facts on the card, without motion.

    Probes number formats, the servo sample period (TIME against the host clock), the torque unit,
    the LS format, error codes, DM redefinition, contour exit, buffer depth and starvation on a
    zero-increment contour, automatic subroutines without thread 0, and the program limits. Writes
    a profile whose settled facts say "measured", and a report. Commissioning replaces the card's
    program with its test programs: upload the motion program afterwards. See docs/commissioning.md.
    """
    from yterm_gen.card import default_card_path, load_card_profile
    from yterm_gen.link.commission import commission, commissioned_profile, report_text
    from yterm_gen.link.probe import card_profile_toml

    if not output.parent.is_dir():
        raise YtgenError(f"{output}: its folder does not exist")
    client, _ = _client(port, baud)
    bundled = load_card_profile(default_card_path())
    with client:
        result = commission(client, bundled, time_probe_s=time_probe_s, torque_axis=torque_axis)
    measured = commissioned_profile(bundled, result, port)
    report = report_text(bundled, result, port)
    from yterm_gen.tables import atomic_write

    atomic_write(output, card_profile_toml(measured, [
        f"Card profile written by ytgen commission on {port}: settled facts say \"measured\".",
        f"Left open: {', '.join(result.unsettled) or 'none'}"]))
    atomic_write(output.with_suffix(".report.txt"), report)
    click.echo(report, nl=False)
    click.echo(f"-> {output}, {output.with_suffix('.report.txt').name}")


@main.command("analyze")
@click.argument("runs", metavar="RUN [RUN_B]", nargs=-1, required=True,
                type=click.Path(file_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Report folder (default: RUN/report).")
@_platform_option
@click.option("--daq", "daq_files", type=click.Path(exists=True, dir_okay=False, path_type=Path), multiple=True,
              help="DAQ file (.lvm, .csv, .tdms) of a run; with two runs, give it twice, in the runs' order. "
                   "Default: RUN/daq.lvm, daq.csv or daq.tdms if present.")
@click.option("--daq-config", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="DAQ channel map and sensitivities (default: the bundled data/daq/colivri-sen.toml).")
@click.option("--cutoff", "cutoff_hz", type=click.FloatRange(0.5, 200.0), default=5.0, show_default=True,
              help="Low-pass cutoff of the head motion (Butterworth, zero phase), both sources [Hz].")
@click.option("--csv-decimal", type=click.Choice([".", ","]), default=".", show_default=True,
              help="CSV DAQ files: decimal separator.")
@click.option("--csv-delimiter", default=None, help="CSV DAQ files: field separator (default ',' with '.' "
                                                     "decimals, ';' with ',').")
@click.option("--csv-header-lines", type=click.IntRange(0, 1000), default=0, show_default=True,
              help="CSV DAQ files: lines to skip before the column names.")
@click.option("--csv-time-column", default="time", show_default=True,
              help="CSV DAQ files: the time column, in seconds.")
def analyze_cmd(runs: tuple[Path, ...], output: Path | None, platform_path: Path | None, daq_files: tuple[Path, ...],
                daq_config: Path | None, cutoff_hz: float, csv_decimal: str, csv_delimiter: str | None,
                csv_header_lines: int, csv_time_column: str) -> None:
    """Reconstruct what the platform did in a run and score it against the reference vehicle.

    RUN is a folder as `ytgen run` writes it (manifest.json, card.log, run.json) with the DAQ
    file beside it. Writes REPORT/index.html, REPORT/summary.json (schema in docs/analyze.md) and
    REPORT/actuators.csv, poses.csv, head_motion.csv, sensor_states.csv (of the first run), all
    at once or not at all. With two runs, the summary and the report add their comparison table.
    """
    from yterm_gen import api
    from yterm_gen.progress import Progress

    if len(runs) > 2:
        raise click.UsageError("give one run folder, or two to compare")
    if daq_files and len(daq_files) != len(runs):
        raise click.UsageError(f"{len(runs)} run(s) and {len(daq_files)} --daq file(s): give one --daq per run, "
                               "in the runs' order, or none")
    result = api.analyze(runs, daq=list(daq_files) or None, daq_config=daq_config, cutoff_hz=cutoff_hz,
                         platform=platform_path, progress=Progress("analyze").update,
                         csv={"decimal": csv_decimal, "delimiter": csv_delimiter, "header_lines": csv_header_lines,
                              "time_column": csv_time_column})
    out = output or runs[0] / "report"
    result.write(out)
    doc = result.summary
    for run in doc["runs"]:
        for w in run["warnings"]:
            click.echo(f"warning: {w}", err=True)
        fe = max(v["max_abs"] for v in run["following_error_m"].values())
        click.echo(f"{run['folder']}: {run['log']['inside_contour']} log lines in the contour, following error "
                   f"up to {fe * 1e3:.3f} mm" + (f", DAQ aligned with {run['alignment']['jitter_rms_s'] * 1e3:.3f} ms "
                                                 "rms jitter" if run["alignment"] else ", no DAQ file"))
    click.echo(f"-> {out}/index.html, summary.json")


@main.command("calibrate")
@click.argument("tilts", metavar="TILTS.csv", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@_output_option("Calibrated DAQ map to write (use it with ytgen analyze --daq-config).")
@click.option("--daq-config", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="DAQ map to start from (default: the bundled data/daq/colivri-sen.toml).")
def calibrate_cmd(tilts: Path, output: Path, daq_config: Path | None) -> None:
    """Fit IMU bias and sensitivity from static tilts, by least squares per channel.

    TILTS.csv has roll (deg) and pitch (deg) of each static position and, per DAQ channel, its
    mean reading as <column> (V). Accelerometers get bias and sensitivity (at least 3 positions
    spanning 0.05 g on their axis; tilt far, or turn the IMU over, for the z axis); gyros, at
    rest, get their bias only. Prints the residuals and
    writes the DAQ map with the fitted values (status "measured"). See docs/analyze.md.
    """
    from yterm_gen.analysis.calibrate import calibrated_daq_toml, fit_tilts
    from yterm_gen.daq_config import default_daq_path, load_daq

    daq = load_daq(daq_config or default_daq_path())
    fits = fit_tilts(tilts, daq)
    from yterm_gen.tables import atomic_write

    atomic_write(output, calibrated_daq_toml(daq, fits, tilts.name))
    load_daq(output)  # what was written must load
    click.echo(f"{'channel':>10} {'bias V':>10} {'sensitivity':>18} {'std error':>10} {'residual rms V':>15} "
               f"{'max V':>9}")
    for f in fits:
        unit = "V/(m/s^2)" if f.quantity.startswith("specific_force") else "V/(rad/s)"
        sens = f"{f.sensitivity:.5f}" + ("" if f.sensitivity_fitted else " (nominal)")
        se = f"{f.sensitivity_se:.1e}" if f.sensitivity_fitted else "-"
        click.echo(f"{f.name:>10} {f.bias_v:10.5f} {sens:>18} {se:>10} {f.residual_rms_v:15.2e} "
                   f"{f.residual_max_v:9.2e}  {unit}")
    click.echo(f"-> {output}")


@main.command("tune-cueing")
@click.option("-a", "--algorithm", type=click.Choice(["cwa", "ssc", "mpc"]), required=True,
              help="Algorithm to tune (mpc: its oracle form; the file serves mpc-causal too).")
@click.option("--train", "train", multiple=True, required=True, type=MOTION,
              help="Training motion: a CSV file or a bundled name such as tm1 (repeatable).")
@click.option("--holdout", "holdout", multiple=True, required=True, type=MOTION,
              help="Held-out motion, judged but never trained on (repeatable).")
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output folder: <algorithm>.toml (for simulate/compile) and summary.json.")
@_platform_option
@click.option("--model", default="afferent-ym", show_default=True, help="Vestibular model of the scores.")
@click.option("--cueing-params", "params_file", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              default=None, help="Parameter file to start from (default: data/cueing/<algorithm>.toml).")
@_deprecated("--params", "--cueing-params", "old_params_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--stroke-use", "stroke_use_max", type=click.FloatRange(0.05, 1.0), default=None,
              help="Ceiling on the peak stroke use a tuned run may reach  [default: 0.9].")
@_deprecated("--stroke-use-max", "--stroke-use", "old_stroke_use_max", type=click.FloatRange(0.05, 1.0))
@click.option("--evaluations", type=click.IntRange(5, 5000), default=60, show_default=True,
              help="Nelder-Mead budget (objective evaluations).")
@click.option("--rate", type=click.FloatRange(10.0, 2000.0), default=100.0, show_default=True,
              help="Cueing and evaluation rate [Hz].")
@click.option("--range", "search_range", type=click.FloatRange(1.1, 100.0), default=4.0, show_default=True,
              help="Search each multiplier within 1/RANGE .. RANGE of the starting file's value.")
@_parallel_options
def tune_cueing_cmd(algorithm: str, train: tuple[Path, ...], holdout: tuple[Path, ...], output: Path,
                    platform_path: Path | None, model: str, params_file: Path | None, old_params_file: Path | None,
                    stroke_use_max: float | None, old_stroke_use_max: float | None, evaluations: int, rate: float,
                    search_range: float, jobs: int | None, scheduler: str | None) -> None:
    """Tune a cueing algorithm's parameters on the indicators, judged on held-out motions.

    Minimises the ranking objective J (docs/cueing.md: MAG and VAR totals with missing, spurious
    and false cues weighted 2, each against a platform standing still) relative to the starting
    parameters, on the worst training motion, with the peak stroke use kept under the ceiling.
    Writes OUT/<algorithm>.toml (use it with simulate --cueing-params or compile --cueing-params)
    and OUT/summary.json with before/after on the training and held-out motions. Each
    evaluation scores its motions side by side on --jobs processes (or a Dask --scheduler), with
    the same result as one by one. See docs/cueing.md.
    """
    from yterm_gen.api import simulation_config
    from yterm_gen.cueing_tune import tune
    from yterm_gen.simulate import read_vehicle_motion
    from yterm_gen.tables import staged_outputs

    params_file = _renamed(params_file, old_params_file, "--cueing-params", "--params")
    stroke_use_max = _renamed(stroke_use_max, old_stroke_use_max, "--stroke-use", "--stroke-use-max")
    ceiling = 0.9 if stroke_use_max is None else stroke_use_max
    plat = _load(platform_path)
    config = simulation_config(model=model, rate_hz=rate, cueing_params={algorithm: params_file})
    train_m = [read_vehicle_motion(m) for m in train]
    hold_m = [read_vehicle_motion(m) for m in holdout]
    from yterm_gen.parallel import TaskRunner
    from yterm_gen.progress import Progress

    with TaskRunner(jobs, scheduler) as runner:
        result = tune(algorithm, train_m, hold_m, config, plat, ceiling=ceiling, max_evaluations=evaluations,
                      search_range=search_range, progress=Progress("tune-cueing").update, runner=runner)
    rep = result["report"]
    with staged_outputs(output) as stage:
        (stage / f"{algorithm}.toml").write_text(result["file_text"])
        (stage / "summary.json").write_text(json.dumps(rep, indent=2, sort_keys=True) + "\n")
    for part in ("train", "holdout"):
        for r in rep[part]:
            after = r["after"]["objective"] if r["after"] else float("nan")
            click.echo(f"{part:>8} {r['motion']:<16} J {r['before']['objective']:.3f} -> {after:.3f}  "
                       f"({r['improvement_pct']:+.1f} %)")
    click.echo("multipliers: " + ", ".join(f"{k} x{v:.3f}" for k, v in rep["multipliers"].items()))
    click.echo(f"-> {output}/{algorithm}.toml, summary.json")
