"""Outputs of ``ytgen analyze``: tidy CSVs with units in the headers, and the offline HTML report."""

from __future__ import annotations

import html
from typing import Any

import numpy as np

from yterm_gen.analysis.pipeline import CHANNELS, RunAnalysis
from yterm_gen.report import html_page, html_table, indicator_units, sensor_state_items
from yterm_gen.svgplot import CYCLE, Line, Panel, envelope, figure
from yterm_gen.tables import csv_file

POSE = [("x", "m"), ("y", "m"), ("z", "m"), ("roll", "rad"), ("pitch", "rad"), ("yaw", "rad")]
LEGS = range(1, 7)


def csv_files(res: RunAnalysis) -> dict[str, str]:
    """The run's tables: actuators.csv, poses.csv, head_motion.csv, sensor_states.csv, each with
    its ``-metadata.json`` provenance sidecar."""
    a = res.actuators
    tables = {}
    tables["actuators.csv"] = csv_file(
        ["time (s)"] + [f"leg{i} measured (counts)" for i in LEGS] + [f"leg{i} commanded (counts)" for i in LEGS]
        + [f"leg{i} length (m)" for i in LEGS] + [f"leg{i} following error (m)" for i in LEGS],
        [a.time_s, *a.measured_counts.T, *a.commanded_counts.T, *a.lengths_m.T, *a.following_error_m.T],
        ["%.4f"] + ["%.1f"] * 12 + ["%.9f"] * 12,
        ["ytgen analyze: per log line inside the contour; time on the segment clock",
         "following error = commanded minus measured leg length"])
    tables["poses.csv"] = csv_file(
        ["time (s)"] + [f"{n} measured ({u})" for n, u in POSE] + [f"{n} commanded ({u})" for n, u in POSE]
        + ["fk iterations (1)", "fk residual (m)"],
        [a.time_s, *a.measured_poses.T, *a.commanded_poses.T, a.fk_iterations, a.fk_residual_m],
        ["%.4f"] + ["%.9f"] * 12 + ["%d", "%.3e"],
        ["ytgen analyze: top-platform poses by direct kinematics (warm start)"])
    cols, heads = [res.grid_s], ["time (s)"]
    for hm in (res.commanded, res.kinematic, res.imu):
        if hm is None:
            continue
        heads += [f"f_{c} {hm.source} (m/s^2)" for c in "xyz"] + [f"w_{c} {hm.source} (rad/s)" for c in "xyz"]
        cols += [*hm.specific_force.T, *hm.angular_rate.T]
    tables["head_motion.csv"] = csv_file(heads, cols, ["%.3f"] + ["%.6f"] * (len(cols) - 1),
                                        ["ytgen analyze: motion at the head, head axes, low-pass filtered"])
    if res.s_ref is not None:
        cols, heads = [res.grid_s], ["time (s)"]
        for name, s in [("reference", res.s_ref), *res.states.items()]:
            heads += [f"{ch} {name} ({res.unit})" for ch in CHANNELS]
            cols += list(s.T)
        tables["sensor_states.csv"] = csv_file(heads, cols, ["%.3f"] + ["%.6f"] * (len(cols) - 1),
                                              ["ytgen analyze: sensor-states in the vestibular model's unit"])
    out: dict[str, str] = {}
    for name, table in tables.items():
        out.update(table.files(name))
    return out


#: A run longer than this [s] gets detail windows besides its overview (the longest following
#: error's unless the user picks them: ``ytgen analyze --window A:B``).
LONG_RUN_S = 240.0
#: The automatic detail window's length [s].
DETAIL_S = 60.0


def _span(t: Any, window: tuple[float, float] | None) -> slice:
    """The samples of sorted times ``t`` inside ``window`` (all of them for None)."""
    if window is None:
        return slice(None)
    return slice(int(np.searchsorted(t, window[0], "left")), int(np.searchsorted(t, window[1], "right")))


def _figures(res: RunAnalysis, window: tuple[float, float] | None = None) -> list[str]:
    a = res.actuators
    parts = []
    sa, sg = _span(a.time_s, window), _span(res.grid_s, window)
    ta, tg = a.time_s[sa], res.grid_s[sg]
    if ta.size < 2 or tg.size < 2:
        return ["<p>No logged samples in this window.</p>"]
    legs = [Panel([], "length [mm]"), Panel([], "following error [mm]")]
    for i in range(6):
        legs[0].items.append(Line(*envelope(ta, a.lengths_m[sa, i] * 1e3), CYCLE[i], f"leg {i + 1}"))
        legs[1].items.append(Line(*envelope(ta, a.following_error_m[sa, i] * 1e3), CYCLE[i], f"leg {i + 1}"))
    parts.append("<h3>Actuators (thesis Figures 2.7, 2.8)</h3>"
                 + figure(legs, xlabel="time [s]", legend=legs[0].items, alt="leg lengths and following errors",
                          panel_px=190))
    pose = []
    home = res.home_pose if res.home_pose is not None else np.zeros(6)
    for k, (n, u) in enumerate(POSE):
        scale, unit = (1e3, "mm") if u == "m" else (np.degrees(1.0), "deg")
        pose.append(Panel([Line(*envelope(ta, (a.commanded_poses[sa, k] - home[k]) * scale), "black", "commanded",
                                1.0, "5,3"),
                           Line(*envelope(ta, (a.measured_poses[sa, k] - home[k]) * scale), CYCLE[0], "measured",
                                1.0)],
                          f"{n} [{unit}]"))
    # From home, as the simulate report's trajectory: the same axes read the same in both.
    parts.append("<h3>Pose (thesis Figures 2.9, 2.10)</h3>"
                 "<p>Position of the rotation centre and attitude of the top platform, from home.</p>"
                 + figure(pose, xlabel="time [s]", legend=pose[0].items, alt="commanded and measured pose",
                          panel_px=95))
    head = []
    for k in range(6):
        lines = []
        for c, hm in enumerate(h for h in (res.commanded, res.kinematic, res.imu) if h is not None):
            v = hm.specific_force[sg, k] if k < 3 else np.degrees(hm.angular_rate[sg, k - 3])
            lines.append(Line(*envelope(tg, v), "black" if c == 0 else CYCLE[c - 1], hm.source, 1.0,
                              "5,3" if c == 0 else ""))
        head.append(Panel(lines, f"f_{'xyz'[k]} [m/s2]" if k < 3 else f"w_{'xyz'[k - 3]} [deg/s]"))
    parts.append("<h3>Motion at the head (thesis Figures 2.11, 2.12)</h3>"
                 + figure(head, xlabel="time [s]", legend=head[0].items,
                          alt="specific force and angular rate at the head", panel_px=95))
    if res.s_ref is not None and res.margins is not None:
        source = "imu" if "imu" in res.states else "kinematics"
        unit = res.unit
        states = []
        ref, sim = res.s_ref[sg], res.states[source][sg]
        for k, ch in enumerate(CHANNELS):
            margin = float(res.margins[0][k] if k < 3 else res.margins[1][k - 3])
            organ = "otolith" if k < 3 else "canal"
            items = sensor_state_items(tg, ref[:, k], sim[:, k], margin, f"platform ({source})")
            states.append(Panel(items, f"{ch} [{unit}]", f"{organ} {ch[-1]} (margin {margin:g} {unit})"))
        parts.append(f"<h3>Sensor-states ({source}-based) against the reference vehicle</h3>"
                     + figure(states, xlabel="time [s]", legend=states[0].items, alt="sensor-states", panel_px=95,
                              titled=True))
    return parts


def detail_windows(res: RunAnalysis, picked: list[tuple[float, float]] | None) -> list[tuple[float, float]]:
    """The detail windows of a run's report: those picked, else for a long run the minute around
    its largest following error (none for a short one: the overview shows every second)."""
    if picked:
        return list(picked)
    t = res.actuators.time_s
    if t.size < 2 or t[-1] - t[0] <= LONG_RUN_S:
        return []
    worst = int(np.nanargmax(np.abs(res.actuators.following_error_m).max(axis=1)))
    lo = min(max(float(t[worst]) - DETAIL_S / 2, float(t[0])), float(t[-1]) - DETAIL_S)
    return [(round(lo, 1), round(lo + DETAIL_S, 1))]


def html_report(doc: dict[str, Any], results: list[RunAnalysis],
                windows: list[tuple[float, float]] | None = None) -> str:
    """``index.html``: per run the alignment, error tables, figures (the whole run, then each
    detail window: ``windows``, or :func:`detail_windows`' choice) and indicator tables."""
    body = []
    for run, res in zip(doc["runs"], results, strict=True):
        body.append(f"<h2>Run {html.escape(run['folder'])}: program {html.escape(run['program']['name'])}</h2>")
        for w in run["warnings"]:
            body.append(f'<p class="warn">{html.escape(w)}</p>')
        c = run["card_clock"]
        body.append(f"<p>Card log: {run['log']['lines']} lines ({run['log']['corrupted']} skipped), "
                    f"{run['log']['inside_contour']} inside the contour; tied to the segment clock by the "
                    f"{html.escape(c['reference'])}, residual {c['residual_rms_counts']:.2f} counts rms.</p>")
        al = run["alignment"]
        if al:
            body.append(f"<p>DAQ alignment: {al['matched']} sync edges matched ({al['missing']} missing, "
                        f"{al['extra']} extra), drift {al['drift'] * 100:.4f} %, jitter "
                        f"{al['jitter_rms_s'] * 1e3:.3f} ms rms ({al['jitter_max_s'] * 1e3:.3f} ms max).</p>")
        else:
            body.append("<p>No DAQ file: IMU-based motion not analysed.</p>")
        fe = run["following_error_m"]
        body.append("<h3>Following error per actuator [mm]</h3>" + html_table(
            ["leg", "rms", "max |e|", "mean"],
            [[k, v["rms"] * 1e3, v["max_abs"] * 1e3, v["mean"] * 1e3] for k, v in fe.items()], "{:.3f}"))
        pe = run["pose_error"]
        body.append("<h3>Pose error, measured minus commanded [mm, deg]</h3>" + html_table(
            ["axis", "rms", "max |e|"],
            [[k, v["rms"] * (1e3 if v["unit"] == "m" else np.degrees(1.0)),
              v["max_abs"] * (1e3 if v["unit"] == "m" else np.degrees(1.0))] for k, v in pe.items()], "{:.3f}"))
        dk = run["direct_kinematics"]
        body.append(f"<p>Direct kinematics: {dk['samples']} samples, at most {dk['iterations_max']} iterations, "
                    f"residual at most {dk['residual_max_m']:.2e} m, {dk['failures']} failures.</p>")
        body.append(f"<h2>The whole run ({res.actuators.time_s[0]:.0f} to {res.actuators.time_s[-1]:.0f} s)</h2>")
        body.extend(_figures(res))
        chosen = detail_windows(res, windows)
        for w in chosen:
            body.append(f"<h2>Detail, {w[0]:g} to {w[1]:g} s</h2>")
            body.extend(_figures(res, w))
        if chosen and not windows:
            body.append(f"<p>The detail window above holds the run's largest following error; pick others with "
                        f"<code>ytgen analyze {html.escape(run['folder'])} --window A:B</code> (seconds, repeatable).</p>")
        mu, vu = indicator_units(res.unit) if res.s_ref is not None else ("", "")
        for name, rows in run["indicators"].items():
            # Every class the figures shade, in the simulate report's order and names.
            body.append(f"<h3>Indicators ({html.escape(name)}-based motion; thesis Table 3.3)</h3>" + html_table(
                ["sensor", "axis", f"MAG false ({mu})", f"MAG spurious ({mu})", f"MAG scaled ({mu})",
                 f"MAG missing ({mu})", f"VAR false ({vu})", f"VAR spurious ({vu})", f"VAR scaled ({vu})",
                 f"VAR missing ({vu})"],
                [[r["sensor"], r["axis"], r["mag_false"], r["mag_spurious"], r["mag_scaled"], r["mag_missing"],
                  r["var_false"], r["var_spurious"], r["var_scaled"], r["var_missing"]] for r in rows], "{:.3f}"))
    if doc["comparison"]:
        body.append("<h2>Comparison, (A - B) / A [%], positive = second run better; n/a where A is 0</h2>"
                    + html_table(["source", "sensor", "axis", "MAG false %", "MAG scaled %", "VAR false %",
                                  "VAR scaled %"],
            [[r["source"], r["sensor"], r["axis"], r["mag_false_pct"], r["mag_scaled_pct"], r["var_false_pct"],
              r["var_scaled_pct"]] for r in doc["comparison"]]))
    return html_page("ytgen analyze", "\n".join(body))
