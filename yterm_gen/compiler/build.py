"""``ytgen compile``: from a motion, pose or leg-length file to an SMC-2000 program and its manifest.

See docs/compile.md for what the program does and the formats of the outputs.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kinematics import forward_kinematics_trajectory, leg_lengths
from kinematics.limits import LimitSummary, check_trajectory_blocks
from yterm_gen import __version__
from yterm_gen.card import CardProfile
from yterm_gen.compiler.assemble import (
    Line,
    annotated_text,
    card_text,
    fill,
    load_templates,
    pack,
)
from yterm_gen.compiler.edges import Edges, rest_at_edges
from yterm_gen.compiler.gains import Gains, load_gains
from yterm_gen.compiler.interp import pchip
from yterm_gen.compiler.logline import (
    CHECK_FORMAT,
    LOG_START_MESSAGE,
    manifest_entry,
    snapshot_name,
    snapshot_statements,
)
from yterm_gen.compiler.park import park_counts, park_manifest, park_values, per_axis, register_spans
from yterm_gen.compiler.plan import (
    FIELDS,
    IDENTITY,
    TIME_FORMAT,
    FitError,
    LogPlan,
    LogRequest,
    SyncPlan,
    field_format,
    identity_seconds,
    identity_statements,
    plan_logging,
    plan_sync,
)
from yterm_gen.compiler.segment import Segmentation, segment_adaptive, segment_fixed
from yterm_gen.dmc.lint import lint
from yterm_gen.errors import ConfigError, InputError, LimitError
from yterm_gen.manifest import manifest_json, split_reference
from yterm_gen.platform import Platform
from yterm_gen.servo.model import drive_forces, torque_limit
from yterm_gen.tables import read_table
from yterm_gen.trajectories import is_length_table, is_pose_table, poses_from_table, read_lengths

FloatArray = NDArray[np.float64]


#: What adaptive segments aim at by default [counts]: the executed motion's otolith MAG and VAR
#: stay within 1 % of unsegmented (docs/compile.md).
DEFAULT_AIM_COUNTS = 8.0
#: The most a contour may deviate by default [m of leg length], where its segments cannot be as
#: short as the aim needs. Streamed at 19 200 baud a record must travel while the one before it
#: plays, behind a log line the card may be printing, so segments are 62 to 125 ms long; the
#: bundled 120 s long drive then deviates up to 171 um (138 counts) with the default log, 45 um
#: with --log err@150ms, 12 um with --log none (measured). A quarter of a millimetre is below the
#: servo's own following error on those motions (0.4 to 0.5 mm).
DEFAULT_LIMIT_M = 0.25e-3


def tolerance_for(opts: CompileOptions, platform: Platform) -> float:
    """The most the contour may deviate [counts]: ``--tolerance`` when given (then also the
    segments' aim), else :data:`DEFAULT_LIMIT_M` of leg length."""
    if opts.tolerance_limit_counts is not None:
        return float(opts.tolerance_limit_counts)
    if opts.tolerance_counts is not None:
        return float(opts.tolerance_counts)
    return float(math.floor(DEFAULT_LIMIT_M * platform.encoder.counts_per_m))


def _bundled(what: str) -> Path:
    from yterm_gen.card import default_card_path
    from yterm_gen.compiler.gains import default_gains_path
    from yterm_gen.resources import default_platform_path, resource_dir

    return {"platform": default_platform_path, "card": default_card_path, "gains": default_gains_path,
            "templates": lambda: resource_dir("templates")}[what]()


@dataclass(frozen=True)
class CompileOptions:
    """Everything ``ytgen compile`` can be told (defaults: the bundled platform, card profile,
    gains and templates)."""

    platform_path: Path = field(default_factory=lambda: _bundled("platform"))
    card_path: Path = field(default_factory=lambda: _bundled("card"))
    gains_path: Path = field(default_factory=lambda: _bundled("gains"))
    templates_dir: Path = field(default_factory=lambda: _bundled("templates"))
    algorithm: str = "ssc"
    cueing_params: Path | None = None
    stroke_use: float | None = None
    model: str = "afferent-ym"
    cueing_rate_hz: float = 100.0
    segment_ms: float | None = None
    #: Largest deviation of adaptive segments from the 1 ms trajectory [counts], their aim and
    #: the limit a program is refused beyond; None: the defaults (:func:`tolerance_for`).
    tolerance_counts: float | None = None
    #: A limit other than the aim (the identification aims at 1 count and accepts 8).
    tolerance_limit_counts: float | None = None
    log: LogRequest = field(default_factory=lambda: LogRequest(("pos", "err", "torque"), 0.15, "auto",
                                                                           period_given=False))
    bit_run: int = 1
    bit_sync: int = 2
    sync_period_s: float = 0.5
    baud: int | None = None
    name: str | None = None
    watchdog_s: float = 2.0
    lead_speed_fraction: float = 0.1
    lead_accel_m_s2: float = 0.5
    edge_accel_m_s2: float = 2.0
    stop_decel_min_m_s2: float = 5.0
    report: bool = False
    data_strategy: str = "auto"
    #: A servo file (``ytgen identify``) over the platform file and card profile.
    servo_path: Path | None = None
    #: Legs (1-based) the log records; all six by default (the excitation logs one at a time).
    log_legs: tuple[int, ...] | None = None


def load_setup(opts: CompileOptions) -> tuple[Platform, CardProfile]:
    """The platform and card profile of ``opts``, with its servo file applied."""
    from yterm_gen.servo_file import load_with_servo

    platform, profile = load_with_servo(opts.platform_path, opts.card_path, opts.servo_path)
    if opts.baud is not None:
        profile = profile.with_baud(opts.baud)
    if profile["behaviour.limit_switch_at_stop"]:
        raise FitError(f"{profile.path}: a reverse limit switch trips at the lower stops "
                       f"({profile.describe('behaviour.limit_switch_at_stop')}): the card would refuse every landing "
                       "and the homing probe (TC 22), so no program is compiled for it; move the switches below the "
                       "stops or disable them (CN) and commission again")
    return platform, profile


@dataclass
class Compiled:
    """The outputs of one compilation, in memory until written together.

    ``manifest`` is the manifest file's content as a dict. The cueing reference's series are not
    in it but in the side file ``<name>.reference.npy`` of ``files``, which the manifest names
    with its sha256 (:func:`~yterm_gen.manifest.split_reference`).
    """

    name: str
    files: dict[str, bytes]
    summary: list[str]
    manifest: dict[str, Any]
    report_html: str | None = None
    warnings: list[str] = field(default_factory=list)
    card_warnings: list[str] = field(default_factory=list)

    def write(self, folder: Path) -> list[str]:
        """Write every file (and the cueing report, if made) into ``folder``, all at once or none;
        returns the names written."""
        from yterm_gen.tables import staged_outputs

        with staged_outputs(Path(folder)) as stage:
            for fname, content in self.files.items():
                (stage / fname).write_bytes(content)
            if self.report_html is not None:
                (stage / f"{self.name}.report.html").write_text(self.report_html)
            return sorted(p.name for p in stage.iterdir())


@dataclass(frozen=True)
class Trajectory:
    """The input brought to poses and leg lengths at the input rate."""

    kind: str
    time_s: FloatArray
    poses: FloatArray
    lengths: FloatArray | None
    cueing: dict[str, Any] | None
    cueing_results: Any = None
    cueing_doc: dict[str, Any] | None = None
    input_duration_s: float | None = None  # before any lead-in and run-out

    @property
    def duration_s(self) -> float:
        """The input's duration [s]."""
        return float(self.input_duration_s if self.input_duration_s is not None else self.time_s[-1] - self.time_s[0])


def _load_input(path: Path, opts: CompileOptions, platform: Platform) -> Trajectory:
    table = read_table(path)
    names = table.names
    from yterm_gen.simulate import is_motion_table

    if is_motion_table(names):
        from yterm_gen.cueing_config import PARAM_FILE_OF, load_vestibular
        from yterm_gen.simulate import (
            SimulationConfig,
            margins_for,
            prepare_motion,
            read_vehicle_motion,
            simulate,
            summary,
        )

        model = load_vestibular(opts.model)
        mo, mc = margins_for(model, "preset")
        config = SimulationConfig(opts.cueing_rate_hz, model, mo, mc, "preset", np.zeros(3), np.zeros(3),
                                  opts.stroke_use, param_files={PARAM_FILE_OF[opts.algorithm]: opts.cueing_params})
        vehicle = read_vehicle_motion(path)
        head = prepare_motion(vehicle, config)
        results = simulate(vehicle, [opts.algorithm], config, platform)
        res = results[0]
        doc = summary(results, vehicle, path, config)
        run = res.run
        cue = {
            "algorithm": opts.algorithm,
            "parameters": run.parameters,
            "parameter_file": res.param_file,
            "trans_scale": res.trans_scale,
            "stroke_use_target": opts.stroke_use,
            "vestibular_model": model.name,
            "margins": {"otolith": mo, "canal": mc},
            "rate_hz": opts.cueing_rate_hz,
            "indicators": doc["algorithms"][opts.algorithm]["indicators"],
            "reference": {
                "time_s": _round(run.time_s, 4),
                "vehicle_head_specific_force": _round(head.specific_force, 5),
                "vehicle_head_angular_rate": _round(head.angular_rate, 6),
                "s_ref": _round(run.s_ref, 5),
                "s_sim": _round(run.s_sim, 5),
                "channels": ["oto_x", "oto_y", "oto_z", "scc_x", "scc_y", "scc_z"],
            },
        }
        return Trajectory("vehicle motion", run.time_s - run.time_s[0], res.poses, None, cue, results, doc)
    if is_pose_table(table):
        traj = poses_from_table(table)
        return Trajectory("pose trajectory", traj.time_s - traj.time_s[0], traj.poses, None, None)
    if is_length_table(table):
        t, lengths, _ = read_lengths(path, platform)
        fk = forward_kinematics_trajectory(lengths, platform.geometry, time_s=t,
                                           speed_max_m_s=4.0 * platform.actuator.speed_max_m_s)
        if fk.failures:
            k = int(np.flatnonzero(fk.failed)[0])
            raise InputError(f"{path}: line {table.line_of(k)}: leg lengths have no regular pose (direct "
                             f"kinematics residual {fk.residual_m[k]:.2e} m)")
        return Trajectory("leg lengths", t - t[0], fk.poses, lengths, None)
    raise InputError(f"{path}: not a vehicle motion (f_x, f_y, f_z, w_x, w_y, w_z), pose trajectory "
                     "(x, y, z, roll, pitch, yaw) or leg-length file (leg1 .. leg6); found columns "
                     + ", ".join(f"{n} ({u})" for n, u in zip(table.names, table.units, strict=True)))


def _first_outside(L: FloatArray, g: Any) -> tuple[int, int] | None:
    """(sample, leg) of the first leg length outside the usable stroke (or not finite), if any."""
    bad = ~np.isfinite(L) | (L < g.usable_min_m) | (L > g.usable_max_m)
    if not bad.any():
        return None
    k, leg = np.argwhere(bad)[0]
    return int(k), int(leg)


def _check_stroke_first(path: Path, traj: Trajectory, platform: Platform) -> None:
    """The input's own samples inside the usable stroke: refused at once, before any 1 ms work."""
    g = platform.geometry
    L = traj.lengths if traj.lengths is not None else leg_lengths(traj.poses, g)
    first = _first_outside(L, g)
    if first is not None:
        k, leg = first
        side = "too long" if L[k, leg] > g.usable_max_m else "too short"
        raise LimitError(f"{path}: stroke ({side}) limit exceeded on leg {leg + 1} at t = {traj.time_s[k]:.3f} s: "
                         f"{L[k, leg]:.4f} m outside the usable stroke {g.usable_min_m:.4f}..{g.usable_max_m:.4f} m; "
                         "nothing was compiled")


def _rest_at_edges(path: Path, traj: Trajectory, platform: Platform,
                   opts: CompileOptions) -> tuple[Trajectory, Edges]:
    """The trajectory from rest to rest (lead-in and run-out where needed), time from 0 again."""
    from dataclasses import replace

    g = platform.geometry
    if traj.lengths is not None:
        t, lengths, edges = rest_at_edges(traj.time_s, traj.lengths, lambda x: x, accel_m_s2=opts.edge_accel_m_s2)
        poses = traj.poses
        first = _first_outside(lengths, g)
        if first is not None:
            k, leg = first
            where = "lead-in" if t[k] < traj.time_s[0] else "run-out"
            raise LimitError(f"{path}: the {where} that brings the legs {'from' if where == 'lead-in' else 'to'} rest "
                             f"takes leg {leg + 1} to {lengths[k, leg]:.4f} m at t = {t[k] - t[0]:.3f} s, outside the "
                             f"usable stroke {g.usable_min_m:.4f}..{g.usable_max_m:.4f} m; the input moves too fast "
                             "at its edges; nothing was compiled")
        if edges.lead_in_s or edges.run_out_s:
            fk = forward_kinematics_trajectory(lengths, g, time_s=t, speed_max_m_s=4.0 * platform.actuator.speed_max_m_s)
            poses = fk.poses
        out = replace(traj, time_s=t - t[0], poses=poses, lengths=lengths, input_duration_s=traj.duration_s)
    else:
        t, poses, edges = rest_at_edges(traj.time_s, traj.poses, lambda x: leg_lengths(x, g),
                                        accel_m_s2=opts.edge_accel_m_s2)
        out = replace(traj, time_s=t - t[0], poses=poses, input_duration_s=traj.duration_s)
    if edges.lead_in_s:
        _delay_reference(traj, edges.lead_in_s)
    return out, edges


def _delay_reference(traj: Trajectory, seconds: float) -> None:
    """The cueing reference (if any) moved later by rest added before the trajectory."""
    if traj.cueing is not None:
        ref = traj.cueing["reference"]
        ref["time_s"] = _round(np.asarray(ref["time_s"]) + seconds, 4)


def _round(a: FloatArray, digits: int) -> FloatArray:
    """Rounded for the manifest (kept as an array: :func:`~yterm_gen.manifest.manifest_json`
    writes it)."""
    return np.round(np.asarray(a, dtype=np.float64), digits)


class _Fail:
    """Collects the contour-level safety checks."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def check(self, bad: NDArray[np.bool_], values: FloatArray, limit: float, what: str, unit: str,
              times: FloatArray, fix: str) -> None:
        if not np.any(bad):
            return
        k, leg = (int(v) for v in np.argwhere(bad)[0])
        raise LimitError(f"{self.path}: {what} on leg {leg + 1} at t = {times[k]:.3f} s: {values[k, leg]:.6g} {unit} "
                         f"against a limit of {limit:.6g} {unit}; {fix}")


def _checked_gains(path: Path, profile: CardProfile) -> Gains:
    """The gains file, refused when its gains cannot be card units (``CardGains.unit_problem``)."""
    from yterm_gen.servo.model import CardGains

    gains = load_gains(path)
    problem = CardGains(gains.kp, gains.kd).unit_problem(profile)
    if problem is not None:
        hint = "" if problem.kd is None else f"; write gains.kd = {problem.kd:.4g}"
        raise ConfigError(f"{path}: {problem.message}{hint}")
    return gains


def compile_file(path: Path, opts: CompileOptions) -> Compiled:
    """Compile a motion, pose or leg-length file.

    Parameters
    ----------
    path : Path
        Input CSV; its kind is recognised by its columns.
    opts : CompileOptions
        Files and settings.

    Returns
    -------
    compiled : Compiled
        File contents, terminal summary and manifest; nothing is written here.
    """
    platform, profile = load_setup(opts)
    gains = _checked_gains(opts.gains_path, profile)
    templates = load_templates(opts.templates_dir)
    name = _output_name(opts.name, path.stem)
    for leg, axis in enumerate(platform.card_axes):
        if axis not in profile["servo.axes"]:
            raise FitError(f"{platform.path}: leg {leg + 1} is wired to axis {axis}, which "
                           f"{profile.name} does not have ({profile.describe('servo.axes')})")
    if opts.data_strategy == "inline":
        _refuse_inline_early(path, profile)
    traj = _load_input(path, opts, platform)
    if traj.time_s.size < 2:
        raise InputError(f"{path}: a trajectory needs at least two samples")
    _check_stroke_first(path, traj, platform)
    traj, edges = _rest_at_edges(path, traj, platform, opts)

    sp = profile["servo.sample_period"]
    t_ms, q, report = _servo_samples(path, traj, platform, sp)
    check_t = t_ms
    if not report.ok:
        v = report.violations[0]
        raise LimitError(f"{path}: {v.message()}; nothing was compiled")

    # Thread 0 feeds the contour; the logger (thread 1) and the card watchdog share the interpreter.
    threads_active = (1 if opts.log.strategy == "none" or not opts.log.fields else 2) + 1
    if gains.error_limit_counts > profile["servo.error_limit_max"]:
        raise FitError(f"{gains.path}: error limit {gains.error_limit_counts} counts beyond "
                       f"{profile.describe('servo.error_limit_max')}")
    for key, val in (("kp", gains.kp), ("kd", gains.kd), ("ki", gains.ki)):
        if val > profile[f"servo.{key}_max"]:
            raise FitError(f"{gains.path}: {key.upper()} {val:g} beyond {profile.describe(f'servo.{key}_max')}")
    strategy = opts.data_strategy
    if strategy == "arrays" and not profile["contour.array_arguments"]:
        raise FitError(f"--data arrays needs CD with array arguments, which this card profile does not confirm "
                       f"({profile.describe('contour.array_arguments')}); probe the card or use --data inline")
    duration = float(t_ms[-1] - t_ms[0])
    if strategy == "auto" and not inline_may_fit(duration, profile):
        strategy = "stream"
    tl, tl_note = torque_limit(platform, profile)
    drive, drive_warnings = _drive_check(report, check_t, platform, tl)
    built = _plan_and_build(path, q, strategy, templates, name, platform, profile, gains, opts, threads_active, tl,
                            tl_note)
    if built.findings and strategy == "auto":
        # Inline does not fit: contour data in arrays where the card takes them, else streamed.
        if profile["contour.array_arguments"]:
            built = _plan_and_build(path, q, "arrays", templates, name, platform, profile, gains, opts, threads_active,
                                    tl, tl_note)
        if built.findings or not profile["contour.array_arguments"]:
            built = _plan_and_build(path, q, "stream", templates, name, platform, profile, gains, opts,
                                    threads_active, tl, tl_note)
    findings = built.findings
    seg, sync, log, lead, neutral = built.seg, built.sync, built.log, built.lead, built.neutral
    text, lines, version, mode = built.text, built.lines, built.version, built.mode
    strategy, feeder_time = built.strategy, built.feeder_time
    if built.pad:
        from dataclasses import replace as _replace

        edges = _replace(edges, lead_in_s=edges.lead_in_s + built.pad * sp)
        _delay_reference(traj, built.pad * sp)
    tolerance = tolerance_for(opts, platform)
    if opts.segment_ms is None and seg.worst_deviation > tolerance:
        # A program that cannot meet its tolerance is not emitted: the user chooses what gives.
        um = seg.worst_deviation * platform.encoder.metres_per_count * 1e6
        shortest = int(seg.exponents.min())
        raise FitError(
            f"{path}: the contour deviates up to {seg.worst_deviation:.0f} counts ({um:.0f} um) from the trajectory, "
            f"beyond its tolerance of {tolerance:g} counts"
            + ("" if opts.tolerance_counts is not None or opts.tolerance_limit_counts is not None
               else f" (the default, {DEFAULT_LIMIT_M * 1e3:g} mm of leg)")
            + (f": streamed at {profile['serial.baud']} baud, segments are at least DT {shortest} "
               f"({(1 << shortest) * sp * 1000:.0f} ms), the shortest whose records the line carries; a higher "
               "--baud," if strategy == "stream" else f": segments are at least DT {shortest};")
            + f" or --tolerance {math.ceil(seg.worst_deviation)} or more to accept it")
    if findings:
        shown = "; ".join(f"line {f.line}: {f.message}" for f in findings[:3])
        hint = ("" if profile["contour.array_arguments"] else
                "; contour data in arrays would need CD with array arguments, unconfirmed on this card")
        if strategy == "inline":
            hint += "; --data stream (or auto) feeds the contour from the host"
        raise FitError(f"the program does not pass the card check ({len(findings)} findings): {shown}"
                       + ("" if opts.templates_dir.name == "templates" else f" (templates in {opts.templates_dir})")
                       + hint)
    program_bytes = text.encode("ascii")
    data_csv = _contour_csv(seg, sync, platform) if strategy in ("arrays", "stream") else None
    if strategy == "arrays":
        data_arrays, data_elements = 2 + len(platform.card_axes), (2 + len(platform.card_axes)) * seg.count
    elif strategy == "stream":
        data_arrays = 3 + len(platform.card_axes)
        data_elements = data_arrays * built.feed.ring
    else:
        data_arrays = data_elements = 0
    budget = _budget(text, lines, profile, seg, log, sync, feeder_time, threads_active, sp, mode, opts,
                     data_arrays=data_arrays, data_elements=data_elements, feed=built.feed, tolerance=tolerance)
    budget_text = _budget_text(budget, name)
    manifest = _manifest(path, name, traj, platform, profile, gains, seg, sync, log, program_bytes, version, budget,
                         opts, lead, neutral, tl, tl_note, sp, mode, findings_count=0)
    manifest["contour"]["data"] = {"strategy": strategy}
    # The run identity on the sync line (docs/analyze.md), unless a lab's own main.dmc leaves it out.
    manifest["sync"]["identity"] = (dict(IDENTITY, seconds=identity_seconds())
                                    if "{{run_identity}}" in templates["main.dmc"] else None)
    manifest["edges"] = {"lead_in_s": round(edges.lead_in_s, 6), "run_out_s": round(edges.run_out_s, 6),
                         "accel_m_s2": opts.edge_accel_m_s2}
    manifest["drive"] = drive
    if data_csv is not None:
        manifest["contour"]["data"].update({
            "file": f"{name}.contour.csv", "sha256": hashlib.sha256(data_csv.encode("ascii")).hexdigest(),
            "arrays": data_array_names(platform), "count": seg.count})
    if built.feed is not None:
        from yterm_gen.compiler.stream import ring_names

        manifest["contour"]["data"]["feed"] = built.feed.as_dict()
        manifest["contour"]["data"]["ring"] = {"records": built.feed.ring, "arrays": ring_names(platform.card_axes),
                                               "line_chars": int(profile["program.line_chars"])}
    side = split_reference(manifest, name)
    header = [f"ytgen {__version__}: {name}.dmc, annotated for review; not for download (comments).",
              f"input {path.name} ({traj.kind}), platform {platform.name}, card {profile.name}",
              f"program sha256 {manifest['program']['sha256']}"]
    files = {
        f"{name}.dmc": program_bytes,
        f"{name}.annotated.txt": annotated_text(lines, header).encode("ascii"),
        f"{name}.manifest.json": manifest_json(manifest).encode("ascii"),
        f"{name}.budget.txt": budget_text.encode("ascii"),
    }
    if data_csv is not None:
        files[f"{name}.contour.csv"] = data_csv.encode("ascii")
    if side is not None:
        files[side[0]] = side[1]
    summary_lines = _summary(path, name, traj, seg, mode, budget, log, opts, platform)
    if strategy == "stream":
        f = built.feed.as_dict()
        summary_lines.append(f"  streamed by the host into a ring of {f['ring']} records ({f['slack_s']:.1f} s of contour "
                             f"at least): {f['records']} records, {f['chars_per_s']:.0f} chars/s to the card, at most "
                             f"{f['worst_window_use']:.0%} of the line; file {name}.contour.csv")
    report_html = None
    if opts.report and traj.cueing_results is not None:
        from yterm_gen.report import simulate_report

        report_html = simulate_report(traj.cueing_doc, traj.cueing_results)
    assumed = profile.assumed()
    card_warnings = [(f"the card profile {profile.path.name} holds facts the program's safety or its logged data "
                      f"depend on that are not measured on this card: {', '.join(assumed)}; settle them with ytgen "
                      "commission (docs/commissioning.md) and compile with --card")] if assumed else []
    return Compiled(name, files, summary_lines, manifest, report_html, drive_warnings, card_warnings)


#: Fewest characters one inline segment takes on a program line (``CD 1,1,1,1,1,1;WC``, packed).
_INLINE_SEGMENT_CHARS_MIN = 18
#: Program lines the resident part (setup, protections, handlers, moves) takes at least.
_RESIDENT_LINES_MIN = 90


def _servo_samples(path: Path, traj: Trajectory, platform: Platform,
                   sp: float) -> tuple[FloatArray, FloatArray, LimitSummary]:
    """What the card plays, at every servo sample: its times, the legs' counts, and the check of
    every limit, computed block by block (only the counts are kept whole).

    For a leg-length input the poses come from direct kinematics warm-started along the
    trajectory; for a pose input the lengths from inverse kinematics. PCHIP is local, so each
    block interpolates from the input samples around it alone, with the same result.
    """
    g = platform.geometry
    t_ms = np.arange(0.0, traj.time_s[-1] + 0.5 * sp, sp)
    t_ms = t_ms[t_ms <= traj.time_s[-1] + 1e-12]
    q = np.empty((t_ms.size, 6))
    x = traj.time_s
    warm: list[FloatArray] = []

    def poses_at(lo: int, hi: int) -> FloatArray:
        tb = t_ms[lo:hi]
        i0 = max(0, int(np.searchsorted(x, tb[0])) - 4)
        i1 = min(x.size, int(np.searchsorted(x, tb[-1])) + 4)
        if traj.lengths is not None:
            lengths = pchip(x[i0:i1], traj.lengths[i0:i1], tb)
            fk = forward_kinematics_trajectory(lengths, g, warm[-1] if warm else None, time_s=tb,
                                               speed_max_m_s=4.0 * platform.actuator.speed_max_m_s)
            if fk.failures:
                k = int(np.flatnonzero(fk.failed)[0])
                raise InputError(f"{path}: the interpolated leg lengths at t = {tb[k]:.3f} s have no regular pose "
                                 f"(direct kinematics residual {fk.residual_m[k]:.2e} m)")
            poses = fk.poses
            warm[:] = [poses[-1]]  # near the next block's first sample (the blocks overlap)
        else:
            poses = pchip(x[i0:i1], traj.poses[i0:i1], tb)
            lengths = leg_lengths(poses, g)
        q[lo:hi] = platform.encoder.to_counts(lengths)
        return poses

    # In time blocks keeping only maxima and violations: memory does not grow with the motion.
    report = check_trajectory_blocks(t_ms, poses_at, g, platform.actuator, platform.joints,
                                     platform.moving_body("max"))
    return t_ms, q, report


def _refuse_inline_early(path: Path, profile: CardProfile) -> None:
    """``--data inline`` for an input far too long: refused from its time column alone, before
    cueing and the servo-sample pipeline."""
    table = read_table(path)
    if not table.has("time", "time"):
        return
    t = table.column("time", "time")
    duration = float(t[-1] - t[0]) if t.size else 0.0
    if not inline_may_fit(duration, profile):
        raise FitError(f"{path}: {duration:.0f} s of motion cannot fit the program memory inline "
                       f"({profile.describe('program.lines')}) however it is segmented; --data stream (or auto) "
                       "feeds the contour from the host")


def inline_may_fit(duration_s: float, profile: CardProfile) -> bool:
    """False when no segmentation of a contour this long can fit the program memory inline.

    A lower bound from the duration alone (segments at most 2^dt_max samples long, each at least
    ``CD`` of six one-digit increments and ``WC``): it needs no trajectory work, so that a motion
    far too long is refused, or streamed, in a moment.
    """
    sp = profile["servo.sample_period"]
    segments = duration_s / ((1 << profile["contour.dt_max"]) * sp)
    per_line = max(1, (profile["program.line_chars"] + 1) // _INLINE_SEGMENT_CHARS_MIN)
    return _RESIDENT_LINES_MIN + segments / per_line <= profile["program.lines"]


@dataclass
class _Built:
    strategy: str
    seg: Segmentation
    mode: str
    sync: SyncPlan
    log: LogPlan
    lead: dict[str, Any]
    neutral: NDArray[np.int64]
    text: str
    lines: list[Line]
    version: int
    findings: list[Any]
    feeder_time: float
    feed: Any = None
    #: Servo samples of rest put before a streamed contour (its first record is the longest one,
    #: so that the host has time for the second).
    pad: int = 0


def _plan_and_build(path: Path, q: FloatArray, strategy: str, templates: dict[str, str], name: str,
                    platform: Platform, profile: CardProfile, gains: Gains, opts: CompileOptions,
                    threads_active: int, tl: float, tl_note: str) -> _Built:
    """Segment the 1 ms leg counts for a data strategy, plan logging and sync, build the program.

    ``auto`` and ``inline`` build inline; ``arrays`` the array loop; ``stream`` the resident
    program with the records for the host (segments long enough for the serial line to carry
    each record in its window, :mod:`yterm_gen.compiler.stream`).
    """
    from yterm_gen.compiler.stream import (
        plan_feed,
        player_commands,
        player_lines,
        ring_names,
        ring_size,
        stream_dt_min,
    )

    sp = profile["servo.sample_period"]
    ct = profile["timing.command_time"]
    # Inline: CD, WC and at most a DT change and a sync toggle per segment; the array loop adds the
    # counter and the jump (DT, CD, WC, OB, YN=YN+1, JP). Streamed, thread 0 plays the ring: its
    # loop's statements (compiler.stream.player_lines).
    names = ring_names(platform.card_axes)
    if strategy == "stream":
        feeder_cmds = player_commands(player_lines(names, list(platform.card_axes), 64, 1000, 8, "",
                                                   int(profile["program.line_chars"])))
    else:
        feeder_cmds = {"arrays": 6}.get(strategy, 4)
    feeder_time = feeder_cmds * ct * threads_active
    dt_min = profile["contour.dt_min"]
    while (1 << dt_min) * sp < 2.0 * feeder_time and dt_min < profile["contour.dt_max"]:
        dt_min += 1
    pad = 0
    if strategy == "stream":
        dt_min = max(dt_min, stream_dt_min(profile, len(platform.card_axes)))

    def segment(dt_lo: int) -> tuple[Segmentation, str]:
        if opts.segment_ms is not None:
            exp = round(math.log2(opts.segment_ms * 1e-3 / sp))
            # Segments are 2^n servo samples; the nominal milliseconds name the nearest (16 ms is 2^4
            # samples of 976.5625 us = 15.625 ms on this card).
            if not (dt_lo <= exp <= profile["contour.dt_max"]) or abs((1 << exp) * sp / (opts.segment_ms * 1e-3) - 1) > 0.05:
                raise InputError(f"--segment-ms {opts.segment_ms:g}: segments are 2^n samples of {sp * 1000:g} ms with "
                                 f"n in {dt_lo}..{profile['contour.dt_max']} (feeder"
                                 + (", serial line" if strategy == "stream" else "")
                                 + f" and {profile.describe('contour.dt_max')})")
            return segment_fixed(q, exp, pad), f"fixed DT {exp}"
        # The segments aim at --tolerance, or by default at 8 counts (as short as the line allows
        # where that is not reached); the default's limit is the bound accepted, not the aim.
        aim = opts.tolerance_counts if opts.tolerance_counts is not None else DEFAULT_AIM_COUNTS
        return segment_adaptive(q, aim, dt_lo, profile["contour.dt_max"],
                                profile["contour.increment_max"], pad), "adaptive"

    seg, mode = segment(dt_min)
    feed = None
    if strategy == "stream":
        cap = profile["serial.utilisation_max"]
        while True:
            sync0 = plan_sync(seg.boundaries, sp, opts.sync_period_s, opts.bit_run, opts.bit_sync, profile)
            ring = ring_size(float((1 << int(seg.exponents.min())) * sp), profile,
                             int(profile["arrays.elements"]), len(names))
            feed = plan_feed(seg.exponents, _sync_states(seg, sync0), seg.increments,
                             names, ring, profile)
            if feed.worst_window_use <= cap:
                break
            if dt_min >= profile["contour.dt_max"] or opts.segment_ms is not None:
                raise FitError(f"the streamed contour does not fit the serial line: records from {feed.worst_record} "
                               f"need {feed.worst_window_use:.0%} of it at {profile['serial.baud']} baud "
                               f"(cap {cap:.0%}, {profile.describe('serial.baud')}); a higher --baud, "
                               "or longer segments (--segment-ms)")
            dt_min += 1
            seg, mode = segment(dt_min)
    _check_contour(path, seg, platform, profile, sp)
    stop_decel, stop_note = _stop_decel(path, seg, platform, profile, sp, opts)
    g = platform.geometry
    neutral = np.rint(platform.encoder.to_counts(leg_lengths(g.home_pose, g))).astype(np.int64)[0]
    first = seg.targets[0]
    lead = _lead_move(first - np.asarray(park_counts(platform)["zone_top"], dtype=np.int64), platform, opts, profile)
    lead["stop"] = {"dc": stop_decel, **stop_note}
    contour_s = float(seg.boundaries[-1] * sp)
    legs = opts.log_legs or tuple(range(1, 7))
    # The recorder starts at the contour and stops by itself; the other loggers run from the lift.
    log_s = contour_s + (0.2 if opts.log.strategy == "record" else 2.0 * lead["time_s"] + 2.0)
    log = plan_logging(opts.log, [platform.card_axes[i - 1] for i in legs], log_s, profile, legs,
                       reserved_cps=feed.acks_per_s if feed is not None else 0.0)
    if feed is not None and len(names) * feed.ring + log.elements > profile["arrays.elements"]:
        raise FitError(f"the streamed contour's ring ({len(names)} arrays of {feed.ring}) and the log's arrays "
                       f"({log.elements} elements) do not fit {profile.describe('arrays.elements')}; --log stream")
    sync = plan_sync(seg.boundaries, sp, opts.sync_period_s, opts.bit_run, opts.bit_sync, profile)
    program = "inline" if strategy == "auto" else strategy
    if program == "arrays":
        loop_time = 6 * ct * threads_active
        fits_arrays = (
            (2 + len(platform.card_axes)) * seg.count + log.elements <= profile["arrays.elements"]
            and 2 + len(platform.card_axes) + len(log.arrays) <= profile["arrays.count"])
        if not fits_arrays:
            raise FitError(f"contour data of {seg.count} segments in {2 + len(platform.card_axes)} arrays does "
                           f"not fit {profile.describe('arrays.elements')} and {profile.describe('arrays.count')}; "
                           "--data stream feeds them from the host")
        shortest = (1 << int(seg.exponents.min())) * sp
        if shortest < 2.0 * loop_time:
            raise FitError(f"the array loop needs segments of at least {2000 * loop_time:.0f} ms, longer than the "
                           f"shortest here ({shortest * 1000:.0f} ms); a larger --tolerance")
    text, lines, version, findings = _build_program(templates, name, platform, profile, gains, seg, sync, log, lead,
                                                    neutral, first, tl, tl_note, opts, contour_s, program,
                                                    feed.ring if feed is not None else 0)
    return _Built(program, seg, mode, sync, log, lead, neutral, text, lines, version, findings, feeder_time, feed, pad)


def _output_name(given: str | None, default: str) -> str:
    """The outputs' base name: a plain file name, so that nothing is written outside -o."""
    import re

    name = given if given is not None else default
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}", name):
        what = "--name" if given is not None else "the input's file name"
        raise InputError(f"{what} {name!r}: a base name must be letters, digits, '.', '_' or '-' (at most 64, no "
                         "folders), so that every output lands in the output folder")
    return name


def compile_homing(opts: CompileOptions) -> Compiled:
    """The homing program for the platform, card and gains of ``opts`` (see docs/safety.md).

    Returns
    -------
    compiled : Compiled
        ``<name>.dmc`` (name ``home`` unless ``opts.name``), its annotated twin and its manifest.
    """
    from yterm_gen.compiler.park import homing_files, homing_program

    platform, profile = load_setup(opts)
    gains = _checked_gains(opts.gains_path, profile)
    templates = load_templates(opts.templates_dir)
    name = _output_name(opts.name, "home")
    tl, _ = torque_limit(platform, profile)
    text, lines, version = homing_program(templates, platform, profile, gains, tl, opts.watchdog_s,
                                          str(opts.templates_dir / "home.dmc"))
    findings = lint(text, profile, registers=register_spans(platform))
    if findings:
        shown = "; ".join(f"line {f.line}: {f.message}" for f in findings[:3])
        raise FitError(f"the homing program does not pass the card check ({len(findings)} findings): {shown}")
    files = homing_files(name, text, lines, version, platform, profile, gains, tl, opts.watchdog_s)
    park = platform.park
    summary = [f"compiled the homing program -> {name}.dmc",
               (f"  {len(lines)} lines; probe {park.press_m * 1000:g} mm onto the lower stops at "
               f"{park.landing_speed_m_s * 1000:g} mm/s, TL {min(tl, park.home_torque_limit_v):g} V; "
               f"registers defined as {platform.encoder.offset_counts.tolist()[0]} counts there")]
    manifest = json.loads(files[f"{name}.manifest.json"])
    return Compiled(name, files, summary, manifest)


def _drive_check(report: LimitSummary, time_s: FloatArray, platform: Platform,
                 tl: float) -> tuple[dict[str, Any], list[str]]:
    """The leg force the drive gives at the program's TL, under both readings of the amplifier gain.

    TL is chosen so that the larger reading cannot exceed the actuator's peak force. Under the
    smaller reading the drive gives less: a leg that needs more than that saturates the servo,
    its following error grows and the card's error limit stops the run. That is a warning, not a
    refusal: which reading is right is for the amplifier's manual to say.
    """
    gain = float(platform.amplifier_gain.value)
    force = drive_forces(platform, tl)
    doc: dict[str, Any] = {"torque_limit_v": tl, "force_at_tl_n": force, "amplifier_gain_status":
                           platform.amplifier_gain.status, "peak_leg_force_n": None}
    warnings: list[str] = []
    if report.peak_force_n is None or report.peak_force_sample is None:
        return doc, warnings
    leg = int(np.argmax(report.peak_force_n))
    k = int(report.peak_force_sample[leg])
    peak = float(report.peak_force_n[leg])
    doc["peak_leg_force_n"] = peak
    low_unit = min(force, key=force.get)
    if peak > force[low_unit] and len(force) == 1:
        warnings.append(f"leg {leg + 1} needs {peak:.0f} N at t = {float(time_s[k]):.3f} s; at TL {tl:g} V the drive "
                        f"gives {force[low_unit]:.0f} N (amplifier gain {gain:g} {low_unit}, "
                        f"{platform.amplifier_gain.status}): the servo saturates and the error limit may stop the run")
    elif peak > force[low_unit]:
        warnings.append(f"leg {leg + 1} needs {peak:.0f} N at t = {float(time_s[k]):.3f} s; at TL {tl:g} V the drive "
                        f"gives {force[low_unit]:.0f} N if the amplifier gain {gain:g} is in {low_unit} "
                        f"({platform.amplifier_gain.status}), {max(force.values()):.0f} N if in "
                        f"{max(force, key=force.get)}: the servo may saturate and the error limit stop the run; "
                        "confirm the amplifier gain")
    return doc, warnings


def data_array_names(platform: Platform) -> list[str]:
    """Arrays of the arrays data strategy: DT exponents, sync states, then one per leg."""
    return ["QT", "QS"] + [f"Q{a}" for a in platform.card_axes]


def _sync_states(seg: Segmentation, sync: SyncPlan) -> NDArray[np.int64]:
    """The sync bit's state during each segment (it starts low)."""
    state = np.zeros(seg.count, dtype=np.int64)
    cur = 0
    toggles = {i: st for i, _, st in sync.toggles}
    for i in range(seg.count):
        cur = toggles.get(i, cur)
        state[i] = cur
    return state


def _contour_csv(seg: Segmentation, sync: SyncPlan, platform: Platform) -> str:
    state = _sync_states(seg, sync)
    names = data_array_names(platform)
    rows = np.column_stack([seg.exponents, state, seg.increments])
    return ",".join(names) + "\n" + "".join(",".join(str(int(v)) for v in r) + "\n" for r in rows)


def _build_program(templates: dict[str, str], name: str, platform: Platform, profile: CardProfile, gains: Gains,
                   seg: Segmentation, sync: SyncPlan, log: LogPlan, lead: dict[str, Any], neutral: NDArray[np.int64],
                   first: NDArray[np.int64], tl: float, tl_note: str, opts: CompileOptions, contour_s: float,
                   strategy: str, ring: int = 0) -> tuple[str, list[Line], int, list[Any]]:
    values = _template_values(name, platform, profile, gains, seg, sync, log, lead, neutral, first, tl, tl_note,
                              opts, contour_s)
    if not profile["behaviour.st_ends_contour"]:
        placed = templates["main.dmc"] + templates["handlers.dmc"]
        missing = [k for k in ("contour_flag_init", "contour_flag_on", "contour_flag_off", "contour_exit")
                   if "{{" + k + "}}" not in placed]
        if missing:
            raise FitError("this card's ST leaves contour mode on (behaviour.st_ends_contour): the templates must "
                           "place " + ", ".join("{{" + k + "}}" for k in missing) + " so that a fault stop ends it")
    if strategy == "arrays":
        names = data_array_names(platform)
        args = ",".join(f"{n}[YN]" for n in names[2:])
        if "{{data_check}}" not in templates["main.dmc"]:
            raise FitError("main.dmc must place {{data_check}} before the first motion for contour data in arrays")
        values["data_check"] = [
            Line(f"YK={seg.count};YV=QT[YK-1]", "reading the last exponent fails (command error) if the arrays "
                 "were not downloaded"),
            Line(f"JP #DATAOK,(YV>={profile['contour.dt_min']})&(YV<={profile['contour.dt_max']})"),
            Line('MG {^13}{^10}"YTGEN NO CONTOUR DATA"'),
            Line("EN"),
            Line("#DATAOK"),
        ]
        values["contour"] = [
            Line("YN=0", f"{seg.count} segments from arrays {', '.join(names)} (downloaded with the program); "
                 "the loop plays one per turn"),
            Line("#PLAY"),
            Line(f"DT QT[YN];CD {args};WC;OB {sync.bit_sync},QS[YN]"),
            Line("YN=YN+1;JP #PLAY,YN<YK"),
        ]
    if strategy == "stream":
        from yterm_gen.compiler.stream import player_handlers, player_lines, player_setup, ring_names

        if "{{feed_handler}}" not in templates["handlers.dmc"]:
            raise FitError("handlers.dmc must place {{feed_handler}} for a streamed contour")
        if "{{data_check}}" not in templates["main.dmc"]:
            raise FitError("main.dmc must place {{data_check}} before the watchdog starts for a streamed contour")
        if not profile["contour.variable_arguments"]:
            raise FitError("the streamed contour's player gives CD variables, which this card profile says the card "
                           f"refuses ({profile.describe('contour.variable_arguments')}); --data inline, or a higher "
                           "--baud does not help: a motion this long needs another card")
        if profile["behaviour.da_undefined"] != "accepted":
            raise FitError("the streamed contour's ring frees its arrays first, which this card profile says the card "
                           f"refuses for arrays that do not exist ({profile.describe('behaviour.da_undefined')})")
        names = ring_names(platform.card_axes)
        setup = pack(player_setup(names, ring), profile["program.line_chars"])
        setup[0] = Line(setup[0].code, f"the ring of {ring} records the host fills (compiler.stream): DT, sync, "
                        "each leg's increment, the record's check")
        values["data_check"] = [*setup, Line('MG {^13}{^10}"YTGEN FEED"', f"the host fills the ring from here; "
                                             f"{seg.count} records in all")]
        cd_args = per_axis(platform, profile, [f"YG{a}" for a in platform.card_axes])
        player = player_lines(names, list(platform.card_axes), ring, seg.count, sync.bit_sync, cd_args,
                              profile["program.line_chars"])
        player[0] = Line(player[0].code, f"{seg.count} segments from the ring, one per turn")
        values["contour"] = player
        values["feed_handler"] = player_handlers()
    lines = _assemble(templates, values, log, opts)
    text0 = card_text(lines)
    version = int(hashlib.sha256(text0.encode("ascii")).hexdigest()[:7], 16)
    values["version"] = str(version)
    lines = _assemble(templates, values, log, opts)
    text = card_text(lines)
    external = tuple(data_array_names(platform)) if strategy == "arrays" else ()
    return text, lines, version, lint(text, profile, external, register_spans(platform))


def _check_contour(path: Path, seg: Segmentation, platform: Platform, profile: CardProfile, sp: float) -> None:
    """What the program commands, checked once more against stroke, speed and the CD range."""
    f = _Fail(path)
    enc = platform.encoder
    g = platform.geometry
    lo = np.minimum(enc.to_counts(np.full((1, 6), g.usable_min_m)), enc.to_counts(np.full((1, 6), g.usable_max_m)))[0]
    hi = np.maximum(enc.to_counts(np.full((1, 6), g.usable_min_m)), enc.to_counts(np.full((1, 6), g.usable_max_m)))[0]
    times = seg.boundaries * sp
    tg = seg.targets.astype(np.float64)
    f.check(tg > hi, tg, float(hi.max()), "commanded position beyond the usable stroke", "counts", times,
            "reduce the motion")
    f.check(tg < lo, tg, float(lo.min()), "commanded position below the usable stroke", "counts", times,
            "reduce the motion")
    lim = profile["contour.increment_max"]
    inc = np.abs(seg.increments).astype(np.float64)
    f.check(inc > lim, inc, lim, f"CD increment beyond {profile.describe('contour.increment_max')}", "counts",
            times[:-1], "use shorter segments (--segment-ms) or a slower motion")
    seg_t = ((1 << seg.exponents) * sp)[:, None]
    speed = inc / seg_t * enc.metres_per_count
    f.check(speed > platform.actuator.speed_max_m_s, speed, platform.actuator.speed_max_m_s,
            "segment speed beyond the motor's maximum", "m/s", times[:-1], "slow the motion down")


def _stop_decel(path: Path, seg: Segmentation, platform: Platform, profile: CardProfile, sp: float,
                opts: CompileOptions) -> tuple[int, dict[str, Any]]:
    """DC for the contour: a fault stop (``ST``) from any segment must end inside the software limits.

    ``ST`` decelerates every axis at its DC from the speed of the segment playing. The smallest DC
    (at least ``stop_decel_min_m_s2``) that stops every leg, at every segment, before the limit it
    moves towards; refused when that needs more than the actuators' acceleration limit.
    """
    enc, g = platform.encoder, platform.geometry
    soft = g.margin_m / 2.0
    lo_m, hi_m = g.leg_min_m + soft, g.leg_max_m - soft
    starts = enc.to_lengths(seg.targets[:-1].astype(np.float64))
    ends = enc.to_lengths(seg.targets[1:].astype(np.float64))
    seg_t = ((1 << seg.exponents) * sp)[:, None]
    v = (ends - starts) / seg_t  # leg speed in each segment [m/s], + extends
    room = np.where(v > 0, hi_m - np.maximum(starts, ends), np.minimum(starts, ends) - lo_m)
    room = np.maximum(room, 1e-6)
    need = v * v / (2.0 * room)
    a_max = platform.actuator.acceleration_max_m_s2
    k, leg = np.unravel_index(int(np.argmax(need)), need.shape)
    if need[k, leg] > a_max:
        raise LimitError(f"{path}: a fault stop on leg {leg + 1} at t = {seg.boundaries[k] * sp:.3f} s "
                         f"({abs(v[k, leg]):.3f} m/s, {room[k, leg] * 1000:.1f} mm from its travel limit) would "
                         f"need {need[k, leg]:.3g} m/s^2 to stop in time, beyond the {a_max:g} m/s^2 limit; "
                         "slow the motion near the ends of the stroke")
    a = max(opts.stop_decel_min_m_s2, float(need.max()) * 1.1)
    a = min(a, a_max)
    res = profile["ranges.accel_resolution"]
    dc = int(min(max(math.ceil(a * enc.counts_per_m / res) * res, profile["ranges.accel_min"]),
                 profile["ranges.accel_max"]))
    return dc, {"decel_m_s2": dc / enc.counts_per_m, "needed_m_s2": float(need.max()),
                "worst_leg": int(leg) + 1, "worst_t_s": float(seg.boundaries[k] * sp)}


def _lead_move(delta: NDArray[np.int64], platform: Platform, opts: CompileOptions,
               profile: CardProfile) -> dict[str, Any]:
    """Per-axis SP/AC for a coordinated move that brings every leg in at the same time.

    AC and DC are multiples of the card's resolution within its range (``[ranges]``), so the
    card executes exactly the value written, never a rounded one.
    """
    enc = platform.encoder
    v = opts.lead_speed_fraction * platform.actuator.speed_max_m_s * enc.counts_per_m
    a = opts.lead_accel_m_s2 * enc.counts_per_m
    d = np.abs(delta).astype(np.float64)
    dmax = float(d.max())
    scale = d / dmax if dmax > 0 else np.ones(6)
    speeds = np.clip(np.rint(v * scale), 100, profile["ranges.speed_max"]).astype(np.int64)
    res, a_min = profile["ranges.accel_resolution"], profile["ranges.accel_min"]
    a_min = math.ceil(a_min / res) * res
    accels = np.clip(np.floor(a * scale / res) * res, a_min, profile["ranges.accel_max"]).astype(np.int64)
    t = dmax / v + v / a if dmax > 0 else 0.0
    return {"speed": speeds.tolist(), "accel": accels.tolist(), "distance": d.astype(np.int64).tolist(),
            "time_s": t, "speed_m_s": opts.lead_speed_fraction * platform.actuator.speed_max_m_s,
            "accel_m_s2": opts.lead_accel_m_s2}


def _template_values(name: str, platform: Platform, profile: CardProfile, gains: Gains, seg: Segmentation,
                     sync: SyncPlan, log: LogPlan, lead: dict[str, Any], neutral: NDArray[np.int64],
                     first: NDArray[np.int64], tl: float, tl_note: str, opts: CompileOptions,
                     contour_s: float) -> dict[str, Any]:
    axes_used = [a for a in profile["servo.axes"] if a in platform.card_axes]
    axes = "".join(axes_used)

    def per(vals: list[Any]) -> str:
        return per_axis(platform, profile, vals)

    contour: list[str] = []
    toggles = {i: s for i, _, s in sync.toggles}
    current = None
    for i in range(seg.count):
        e = int(seg.exponents[i])
        if e != current:
            contour.append(f"DT {e}")
            current = e
        contour.append("CD " + per(seg.increments[i].tolist()))
        contour.append("WC")
        if i in toggles:
            contour.append(("SB " if toggles[i] else "CB ") + str(sync.bit_sync))
    contour_lines = pack(contour, profile["program.line_chars"])
    zone = np.asarray(park_counts(platform)["zone_top"], dtype=np.int64)
    back = _lead_move(seg.targets[-1] - zone, platform, opts, profile)
    if contour_lines:
        contour_lines[0] = Line(contour_lines[0].code, f"{seg.count} segments ({'fixed' if opts.segment_ms else 'adaptive'}), "
                                f"{contour_s:.3f} s; the sync bit toggles at {len(sync.toggles)} boundaries")

    log_setup: list[Line] = []
    log_start: list[Line] = []
    log_stop: list[Line] = []
    log_body: list[Line] = []
    wait_ms = max(1, round(log.period_s * 1000.0))
    if log.strategy == "stream":
        # The line's values are taken into variables first and checked there (compiler.logline).
        # MG prints its arguments back to back: an explicit " " goes before every value, so that a
        # negative number never runs into the one before it. {N} continues the line.
        snap = pack(snapshot_statements(log.fields, log.axes, profile), profile["program.line_chars"])
        snap[0] = Line(snap[0].code, "the line's time and values, then its check (docs/analyze.md)")
        stmts = [f'MG "L"," ",{_fmt(TIME_FORMAT)}YLT{{N}}']
        items = [(snapshot_name(f, a), field_format(f, profile)) for f in log.fields for a in log.axes]
        items.append(("YLK", CHECK_FORMAT))
        for k in range(0, len(items), 3):
            chunk = items[k : k + 3]
            last = k + 3 >= len(items)
            stmts.append("MG " + ",".join(f'" ",{name}{_fmt(fmt)}' for name, fmt in chunk) + ("" if last else "{N}"))
        log_body = [*snap, *(Line(s) for s in stmts)]
        log_start = [Line("YT0=TIME;YRUN=1;XQ #LOG,1", "start the logging thread; its time column counts "
                          "servo samples from here"), Line(LOG_START_MESSAGE, "the log's origin on the card's clock")]
        log_stop = [Line("YRUN=0", "the logging thread ends at its next turn")]
    elif log.strategy == "arrays":
        dims = [f"DM {nm}[{log.samples}]" for nm in log.arrays]
        log_setup = pack(dims, profile["program.line_chars"])
        sources = ["TIME-YT0"] + [f"_{FIELDS[f][0]}{a}" for f in log.fields for a in log.axes]
        log_body = pack([f"{nm}[YN]={src}" for nm, src in zip(log.arrays, sources, strict=True)],
                        profile["program.line_chars"])
        log_start = [Line("YN=0;YT0=TIME;YRUN=1;XQ #LOG,1", "start the logging thread"),
                     Line(LOG_START_MESSAGE, "the log's origin on the card's clock")]
        log_stop = [Line("YRUN=0", "the logging thread ends at its next turn")]
    elif log.strategy == "record":
        # Deallocate every recorder array any leg's program may have left (an identification runs
        # leg after leg, and the card keeps arrays across downloads; DA of an array that does not
        # exist is accepted, profile behaviour.da_undefined), then dimension this leg's, all in
        # #SETUP: before anything moves, so that a card without the space refuses on the park.
        if profile["behaviour.da_undefined"] != "accepted":
            raise FitError("the record strategy deallocates arrays that may not exist, which this card profile says "
                           f"the card refuses ({profile.describe('behaviour.da_undefined')})")
        every = [f"Y{FIELDS[f][1]}{n}[]" for n in range(1, len(platform.card_axes) + 1) for f in log.fields]
        frees = [f"DA {','.join(every[k:k + 9])}" for k in range(0, len(every), 9)]
        dims = [f"DM {nm}[{log.samples}]" for nm in log.arrays]
        log_setup = pack([*frees, *dims], profile["program.line_chars"])
        exp = round(math.log2(log.period_s / profile["servo.sample_period"]))
        srcs = [f"_{FIELDS[f][0]}{a}" for f in log.fields for a in log.axes]
        log_start = pack(["RA " + ",".join(f"{nm}[]" for nm in log.arrays), "RD " + ",".join(srcs),
                          f"RC {exp},{log.samples}"], profile["program.line_chars"])
        log_stop = [Line("RC 0", "stop recording")]
    values = park_values(platform, profile, gains, tl, opts.watchdog_s)
    values.update({
        "name": name, "platform": platform.name, "duration": f"{contour_s:.3f}", "axes": axes,
        "lead_speed": per(lead["speed"]), "lead_accel": per(lead["accel"]),
        "lead_speed_back": per(back["speed"]),
        "lead_accel_back": per(back["accel"]),
        "first_point": per(first.tolist()),
        "bit_run": str(sync.bit_run), "bit_sync": str(sync.bit_sync),
        "contour": contour_lines, "zeros": per([0] * 6),
        "stop_decel": per([lead["stop"]["dc"]] * 6),
        "exit_wait": str(_exit_wait_samples(seg, profile)),
        "contour_exit": _contour_exit(profile, per([0] * 6), _exit_wait_samples(seg, profile)),
        **_contour_flag(profile),
        "log_start": log_start, "log_stop": log_stop, "log_setup": log_setup, "log_body": log_body,
        "log_wait": str(wait_ms), "log_samples": str(log.samples),
        "run_identity": [Line(code, note) for code, note in identity_statements(sync.bit_sync)],
        "version": "0", "data_check": [], "feed_check": [], "feed_handler": [],
    })
    return values


def _contour_exit(profile: CardProfile, zeros: str, wait: int) -> list[Line]:
    """The fault stop's own end of contour mode, where ``ST`` leaves the axes in it.

    Where the profile says ``ST`` ends contour mode (``behaviour.st_ends_contour``) nothing is
    needed. Where it does not, ``PA``/``BG`` of the descent would be refused (TC 18) and the wait
    for motion to end might never end: the stop then ends the contour the documented way first,
    when the program is in it (``YCM``).
    """
    if profile["behaviour.st_ends_contour"]:
        return []
    return [Line("JP #YSTOPC,YCM=0", "ST leaves contour mode on this card (behaviour.st_ends_contour): end it"),
            Line(f"DT 0;CD {zeros}"), Line(f"WT {wait}"), Line("#YSTOPC"), Line("YCM=0")]


def _contour_flag(profile: CardProfile) -> dict[str, list[Line]]:
    """``YCM``, set while the program is in contour mode, for a stop that must end it itself
    (only where ``ST`` does not, profile ``behaviour.st_ends_contour``)."""
    if profile["behaviour.st_ends_contour"]:
        return {"contour_flag_init": [], "contour_flag_on": [], "contour_flag_off": []}
    return {"contour_flag_init": [Line("YCM=0", "contour mode off (the fault stop reads it)")],
            "contour_flag_on": [Line("YCM=1", "contour mode on from here: a fault stop ends it itself")],
            "contour_flag_off": [Line("YCM=0")]}


def _exit_wait_samples(seg: Segmentation, profile: CardProfile) -> int:
    """Servo samples after the exit record until the contour has surely ended.

    After the last ``CD ...;WC`` returns, up to ``contour.buffer_segments`` segments may still be
    queued or playing; the wait covers the longest such tail, plus two samples.
    """
    depth = int(profile["contour.buffer_segments"])
    return int(sum(1 << int(e) for e in seg.exponents[-depth:])) + 2


def _fmt(fmt: tuple[int, int]) -> str:
    """``{Fn.m}``."""
    return f"{{F{fmt[0]}.{fmt[1]}}}"


def _assemble(templates: dict[str, str], values: dict[str, Any], log: LogPlan, opts: CompileOptions) -> list[Line]:
    parts = ["main.dmc", "setup.dmc"]
    if log.strategy == "stream":
        parts.append("log_stream.dmc")
    elif log.strategy == "arrays":
        parts.append("log_arrays.dmc")
    parts.append("handlers.dmc")
    lines: list[Line] = []
    for p in parts:
        lines.extend(fill(templates[p], values, str(opts.templates_dir / p)))
    return lines


def _budget(text: str, lines: list[Line], profile: CardProfile, seg: Segmentation, log: LogPlan, sync: SyncPlan,
            feeder_time: float, threads: int, sp: float, mode: str, opts: CompileOptions,
            data_arrays: int = 0, data_elements: int = 0, feed: Any = None,
            tolerance: float | None = None) -> dict[str, Any]:
    from yterm_gen.dmc import parse_program

    prog = parse_program(text)
    code = [ln.code for ln in lines if ln.code]
    labels = [s for s in prog.statements if s.kind == "label"]
    variables = set()
    for s in prog.statements:
        if s.kind == "assign" and not s.index:
            variables.add(s.name)
    shortest = float((1 << int(seg.exponents.min())) * sp)
    rows = [
        ("program lines", len(code), profile["program.lines"], "program.lines"),
        ("program characters", sum(len(c) + 1 for c in code), profile["program.lines"] * (profile["program.line_chars"] + 1),
         "program.line_chars"),
        ("longest line (characters)", max(len(c) for c in code), profile["program.line_chars"], "program.line_chars"),
        ("labels", len(labels), profile["program.labels"], "program.labels"),
        ("longest label (characters)", max(len(s.name) for s in labels), profile["program.label_chars"],
         "program.label_chars"),
        ("variables", len(variables), profile["program.variables"], "program.variables"),
        ("arrays", len(log.arrays) + data_arrays, profile["arrays.count"], "arrays.count"),
        ("array elements", log.elements + data_elements, profile["arrays.elements"], "arrays.elements"),
        ("threads", threads, profile["program.threads"], "program.threads"),
        ("digital outputs (highest bit)", max(sync.bit_run, sync.bit_sync), profile["io.outputs"], "io.outputs"),
        ("largest CD increment (counts)", int(np.abs(seg.increments).max()), profile["contour.increment_max"],
         "contour.increment_max"),
        ("longest segment DT (exponent)", int(seg.exponents.max()), profile["contour.dt_max"], "contour.dt_max"),
        ("serial log (chars/s)", round(log.bytes_per_s + (feed.acks_per_s if feed is not None else 0.0), 1),
         round(profile.chars_per_second * profile["serial.utilisation_max"], 1), "serial.baud"),
    ]
    if feed is not None:
        cap = profile["serial.utilisation_max"]
        rows += [("serial feed to the card (chars/s)", round(feed.chars_per_s, 1),
                  round(profile.chars_per_second * cap, 1), "serial.baud"),
                 ("feed: worst half ring's line use", round(feed.worst_window_use, 3), cap,
                  "serial.utilisation_max")]
    return {
        "rows": [{"resource": r, "used": u, "limit": lim, "use": (u / lim if lim else 0.0),
                  "status": profile.limit(key).status, "key": key} for r, u, lim, key in rows],
        "segments": seg.count,
        "segmentation": mode,
        "dt_range": [int(seg.exponents.min()), int(seg.exponents.max())],
        "dt_allowed": [profile["contour.dt_min"], profile["contour.dt_max"]],
        "tolerance_counts": tolerance if opts.segment_ms is None else None,
        "worst_deviation_counts": seg.worst_deviation,
        "deviation_per_axis_counts": seg.deviation.tolist(),
        "feeder": {"commands_per_segment_max": round(feeder_time / (profile["timing.command_time"] * threads)),
                   "command_time_s": profile["timing.command_time"],
                   "threads_sharing": threads, "time_per_segment_s": feeder_time, "shortest_segment_s": shortest,
                   "margin_s": shortest - feeder_time, "status": profile.limit("timing.command_time").status},
        "program_memory_use": max(len(code) / profile["program.lines"],
                                  sum(len(c) + 1 for c in code) / (profile["program.lines"] * (profile["program.line_chars"] + 1))),
        "log": {"strategy": log.strategy, "reason": log.reason, "rejected": log.rejected},
        "feed": feed.as_dict() if feed is not None else None,
    }


def _budget_text(budget: dict[str, Any], name: str) -> str:
    out = [f"ytgen budget for {name}.dmc (limits from the card profile; status of each limit in the last column)",
           "", f"{'resource':<32} {'used':>10} {'limit':>10} {'use':>7}  limit status"]
    for r in budget["rows"]:
        out.append(f"{r['resource']:<32} {r['used']:>10} {r['limit']:>10} {r['use']:>7.1%}  {r['status']}")
    fd = budget["feeder"]
    tol = budget["tolerance_counts"]
    out += ["",
            f"segments: {budget['segments']} ({budget['segmentation']}), DT {budget['dt_range'][0]}..{budget['dt_range'][1]} "
            f"of {budget['dt_allowed'][0]}..{budget['dt_allowed'][1]}, worst deviation from the servo-sample trajectory "
            f"{budget['worst_deviation_counts']:.1f} counts" + (f" (tolerance {tol:g})" if tol is not None else ""),
            (f"feeder: {fd['commands_per_segment_max']} commands per segment at {fd['command_time_s'] * 1000:.2f} ms "
            f"({fd['status']}) shared by {fd['threads_sharing']} threads = {fd['time_per_segment_s'] * 1000:.2f} ms; "
            f"shortest segment {fd['shortest_segment_s'] * 1000:.0f} ms; margin {fd['margin_s'] * 1000:.2f} ms"),
            f"program memory use: {budget['program_memory_use']:.1%}",
            f"logging: {budget['log']['strategy']}: {budget['log']['reason']}"]
    if budget.get("feed"):
        f = budget["feed"]
        out.append(f"contour streamed by the host into a ring of {f['ring']} records on the card ({f['slack_s']:.2f} s of "
                   f"contour at least): {f['records']} records, {f['chars_per_s']:.0f} chars/s to the card (lines up "
                   f"to {f['longest_line']} characters), {f['ack_chars_per_s']:.0f} chars/s of acknowledgements back; "
                   f"the busiest half ring needs {f['worst_window_use']:.0%} of the line (from record "
                   f"{f['worst_record']}); shortest DT {f['shortest_dt']}")
    out += [f"  not chosen: {r}" for r in budget["log"]["rejected"]]
    return "\n".join(out) + "\n"


def _manifest(path: Path, name: str, traj: Trajectory, platform: Platform, profile: CardProfile, gains: Gains,
              seg: Segmentation, sync: SyncPlan, log: LogPlan, program: bytes, version: int, budget: dict[str, Any],
              opts: CompileOptions, lead: dict[str, Any], neutral: NDArray[np.int64], tl: float, tl_note: str,
              sp: float, mode: str, findings_count: int) -> dict[str, Any]:
    return {
        "schema": "ytgen-manifest/1",
        "ytgen_version": __version__,
        "name": name,
        "input": {"file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "kind": traj.kind,
                  "duration_s": traj.duration_s},
        "program": {"file": f"{name}.dmc", "sha256": hashlib.sha256(program).hexdigest(), "version": version,
                    "lines": program.count(b"\r"), "bytes": len(program), "lint_findings": findings_count},
        "platform": {"name": platform.name, "file": platform.path.name, "sha256": platform.sha256,
                     "card_axes": list(platform.card_axes), "counts_per_m": platform.encoder.counts_per_m,
                     "zero_length_m": platform.encoder.zero_length_m.tolist(),
                     "direction": platform.encoder.direction.tolist(),
                     "offset_counts": platform.encoder.offset_counts.tolist()},
        "card_profile": {"name": profile.name, "file": profile.path.name, "sha256": profile.sha256,
                         "sample_period_s": sp, "time_ticks_per_sample": profile["timing.time_ticks_per_sample"],
                         "torque_unit": profile["format.torque_unit"], "baud": profile["serial.baud"],
                         "threads": profile["program.threads"],
                         "record_torque_full_scale": profile["format.record_torque_full_scale"],
                         "dac_range_v": profile["servo.dac_range_v"], "assumed_facts": profile.assumed()},
        "gains": {"file": gains.path.name, "sha256": gains.sha256, "kp": gains.kp, "kd": gains.kd, "ki": gains.ki,
                  "error_limit_counts": gains.error_limit_counts, "torque_limit_v": tl, "torque_limit_note": tl_note},
        "contour": {
            "segmentation": mode, "tolerance_counts": budget["tolerance_counts"],
            "worst_deviation_counts": seg.worst_deviation,
            "segment_exponents": seg.exponents.tolist(),
            "segment_start_samples": seg.boundaries[:-1].tolist(),
            "segment_start_s": np.round(seg.boundaries[:-1] * sp, 6).tolist(),
            "end_sample": int(seg.boundaries[-1]),
            "boundary_counts": seg.targets.tolist(),
        },
        "moves": {"neutral_counts": neutral.tolist(), "first_counts": seg.targets[0].tolist(), "lead": lead},
        "park": park_manifest(platform, opts.watchdog_s),
        "kind": "motion", "start_label": "#RUN", "end_message": "YTGEN DONE",
        "logging": {"strategy": log.strategy, "fields": list(log.fields), "period_s": log.period_s,
                    "columns": log.columns, "samples": log.samples, "arrays": log.arrays,
                    "line_format": ("L TIME " + " ".join(log.columns[1:]) + " CHECK") if log.strategy == "stream"
                    else None,
                    "check": (manifest_entry(log.fields, log.axes, profile) if log.strategy == "stream" else None),
                    "bytes_per_s": log.bytes_per_s, "reason": log.reason, "rejected": log.rejected},
        "sync": {"bit_run": sync.bit_run, "bit_sync": sync.bit_sync, "period_s": sync.period_s,
                 "latency_samples": 1,
                 "toggles": [{"segment": i, "sample": s, "state": st} for i, s, st in sync.toggles]},
        "cueing": traj.cueing,
        "budget": budget,
        "servo": (None if platform.servo_path is None else
                  {"file": platform.servo_path.name, "sha256": platform.servo_sha256}),
    }


def _summary(path: Path, name: str, traj: Trajectory, seg: Segmentation, mode: str, budget: dict[str, Any],
             log: LogPlan, opts: CompileOptions, platform: Platform) -> list[str]:
    rows = {r["resource"]: r for r in budget["rows"]}
    um = seg.worst_deviation * platform.encoder.metres_per_count * 1e6
    src = traj.kind + (f" -> {opts.algorithm}" if traj.cueing else "")
    return [
        f"compiled {path.name} ({src}, {traj.duration_s:.2f} s) -> {name}.dmc",
        (f"  segments {seg.count} {mode}, DT {int(seg.exponents.min())}..{int(seg.exponents.max())}, "
        f"worst deviation {seg.worst_deviation:.1f} counts ({um:.1f} um)"),
        (f"  program {rows['program lines']['used']}/{rows['program lines']['limit']} lines, "
        f"{rows['labels']['used']} labels, {rows['variables']['used']} variables; "
        f"memory use {budget['program_memory_use']:.1%}"),
        f"  logging {log.strategy}" + (f" {','.join(log.fields)} every {log.period_s * 1000:.0f} ms" if log.fields else "")
        + (f" ({log.bytes_per_s:.0f} chars/s)" if log.strategy == "stream" else ""),
        f"  feeder margin {budget['feeder']['margin_s'] * 1000:.2f} ms per segment",
    ]
