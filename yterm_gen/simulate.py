"""``ytgen simulate`` and ``ytgen motion``: what the commands write of a cueing run
(:mod:`yterm_gen.cueing_run`): the motion, pose and sensor-state CSVs and the terminal table.
"""

from __future__ import annotations

from typing import Any

from cueing.motion import VehicleMotion
from cueing.vestibular import CHANNELS
from yterm_gen.cueing_run import MOTION_HEADERS, AlgorithmResult
from yterm_gen.tables import CsvFile, csv_file, no_negative_zero
from yterm_gen.trajectories import POSE_HEADERS


def motion_csv(motion: VehicleMotion) -> CsvFile:
    """CSV of a vehicle motion, with its provenance notes.

    Parameters
    ----------
    motion : VehicleMotion
        Motion to write.

    Returns
    -------
    csv : CsvFile
        Header with units, deterministic number formatting.
    """
    cols = [motion.time_s, *motion.specific_force.T, *motion.angular_rate.T]
    return csv_file(MOTION_HEADERS, cols, ["%.4f"] + ["%.6f"] * 6,
                          [f"ytgen: vehicle motion '{motion.name}'", motion.description,
                           "specific force f = a - g in vehicle axes (x forward, y left, z up; +9.81 at rest)"])


def pose_csv(res: AlgorithmResult) -> CsvFile:
    """CSV of an algorithm's platform trajectory (``<algorithm>_pose.csv``)."""
    return csv_file(POSE_HEADERS, [res.run.time_s, *res.poses.T], ["%.4f"] + ["%.9f"] * 6,
                          [f"ytgen: platform trajectory from {res.title}"])


def sensors_csv(res: AlgorithmResult, unit: str) -> CsvFile:
    """CSV of reference and simulator sensor-states (``<algorithm>_sensors.csv``), named as
    ``ytgen analyze``'s sensor_states.csv names them: ``oto_x reference``, and ``oto_x planned``
    for the platform's motion the cueing plans (what a compiled program's analysis calls planned)."""
    u = "spikes/s" if unit == "spikes/s" else "1"
    headers = (["time (s)"] + [f"{c} reference ({u})" for c in CHANNELS]
               + [f"{c} planned ({u})" for c in CHANNELS])
    cols = [res.run.time_s, *res.run.s_ref.T, *res.run.s_sim.T]
    return csv_file(headers, cols, ["%.4f"] + ["%.6f"] * 12,
                          [(f"ytgen: sensor-states, vehicle (reference) and the platform's motion the cueing "
                            f"plans (planned), {res.title}")])


def terminal_table(doc: dict[str, Any]) -> list[str]:
    """The short table printed by ``ytgen simulate``: per algorithm its objective J, its totals,
    and the stroke and rotation it uses; then the otolith MAG per class and axis."""
    lines = [(f"{'algorithm':<12} {'J':>6} {'oto MAG':>9} {'oto VAR':>9} {'scc MAG':>8} {'scc VAR':>8} "
              f"{'stroke':>7} {'mean':>6} {'rot deg/s':>9}")]
    for name, a in doc["algorithms"].items():
        t, so = a["totals"], a["stroke_use_over_time"]
        lines.append(f"{name:<12} {a['objective']:6.3f} {t['otolith']['MAG_TOTAL']:9.1f} {t['otolith']['VAR_TOTAL']:9.1f} "
                     f"{t['canal']['MAG_TOTAL']:8.1f} {t['canal']['VAR_TOTAL']:8.1f} {a['peak_stroke_use']:6.0%} "
                     f"{so['mean']:6.0%} {a['peak_rotation_rate_deg_s']:9.1f}")
    base = doc["objective_baseline"]
    held = ("standing still" if base["kind"] == "still" else
            f"a tilt held from the start, roll {base['roll_deg']:.2f} deg, pitch {base['pitch_deg']:.2f} deg")
    lines.append(f"J: 1 = as good as the best cueing that knows nothing of the vehicle's time course (here {held}), "
                 "lower is better (ytgen docs cueing)")
    lines.append(f"{'otolith MAG':<12} {'axis':<4} {'false':>8} {'spurious':>9} {'scaled':>8} {'missing':>8} {'corr':>6}")
    for name, a in doc["algorithms"].items():
        for axis in "xyz":
            s = a["indicators"]["otolith"][axis]
            corr = "   n/a" if s["correlation"] is None else f"{s['correlation']:6.2f}"
            lines.append(f"{name:<12} {axis:<4} {s['mag']['false']:8.1f} {s['mag']['spurious']:9.1f} "
                         f"{s['mag']['scaled']:8.1f} {s['mag']['missing']:8.1f} {corr}")
    lines.append(f"{'phase':<12} {'channel':<7} {'corr at 0':>9} {'peak corr':>9} {'at lag s':>8}")
    for name, a in doc["algorithms"].items():
        for organ, prefix in (("otolith", "oto"), ("canal", "scc")):
            for axis in "xyz":
                s = a["indicators"][organ][axis]
                if s["correlation"] is None or s.get("peak_correlation") is None:
                    continue
                bound = " (search bound)" if s["delay_at_bound"] else ""
                lines.append(f"{name:<12} {prefix}_{axis:<3} {s['correlation']:9.2f} {s['peak_correlation']:9.2f} "
                             f"{s['delay_s']:8.2f}{bound}")

    def pct(v: float | None) -> str:
        return "n/a" if v is None else no_negative_zero(f"{v:+.1f} %")

    for row in doc.get("objective_comparison", []):
        lines.append(f"{row['algorithm']} vs {row['baseline']}: J {pct(row['objective_pct'])} (positive = better)")
    for row in doc["comparison"]:
        if row["sensor"] == "otolith":

            lines.append(f"{row['algorithm']} vs {row['baseline']} oto {row['axis']}: MAG false "
                         f"{pct(row['mag_false_pct'])}, scaled {pct(row['mag_scaled_pct'])}; VAR false "
                         f"{pct(row['var_false_pct'])}, scaled {pct(row['var_scaled_pct'])} (positive = better)")
    return lines
