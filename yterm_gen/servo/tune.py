"""``ytgen tune``: assess or search PD gains, and write gains.toml, summary.json and report.html."""

from __future__ import annotations

import html
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from yterm_gen import __version__
from yterm_gen.card import CardProfile
from yterm_gen.errors import YtgenError
from yterm_gen.platform import Platform
from yterm_gen.report import html_page, html_table, img_tag
from yterm_gen.servo.model import AxisParameters, CardGains, axis_parameters
from yterm_gen.servo.robust import (
    PERFORMANCE_BAND_RAD_S,
    Assessment,
    LoadRange,
    assess,
    search_gains,
    time_domain_check,
)
from yterm_gen.tables import json_ready


@dataclass(frozen=True)
class TuneRequest:
    """What ``ytgen tune`` was asked."""

    gains: CardGains
    loads: LoadRange
    gamma: float
    search: bool
    weight: str
    extra_delay: int
    hf_gain_max: float
    error_limit_counts: int


def workspace_loads(platform: Platform) -> LoadRange:
    """Load range from the workspace sweep: the inertial self-mass each leg sees (heaviest passenger too).

    Parameters
    ----------
    platform : Platform
        Platform.

    Returns
    -------
    loads : LoadRange
        Minimum and maximum of the inertial equivalent mass per leg; nominal is their mean.
    """
    from yterm_gen.trajectories import workspace_figures

    fig = workspace_figures(platform, samples=4000)
    lo, hi = fig["overall_kg"]["inertial"]
    return LoadRange(lo, 0.5 * (lo + hi), hi, f"workspace sweep (inertial self-mass, {fig['sweep']['feasible']} poses)")


def run_tune(platform: Platform, profile: CardProfile, req: TuneRequest,
             progress: Callable[[str, float, str], None] | None = None) -> dict[str, Any]:
    """Assess (and optionally search) gains; return every output as text.

    Parameters
    ----------
    platform : Platform
        Motor, screw, amplifier data.
    profile : CardProfile
        Gain scale, sample period, DAC.
    req : TuneRequest
        Gains, loads, gamma and options.
    progress : callable, optional
        Feedback of the gain search (``--search``), as ``progress(phase, fraction, detail)``.

    Returns
    -------
    out : dict
        ``gains.toml``, ``summary.json``, ``report.html`` contents and the terminal lines.
    """
    params = axis_parameters(platform, profile)
    # The loop delay a servo file identified comes on top of the requested extra samples.
    req = replace(req, extra_delay=req.extra_delay + params.delay_samples)
    given = assess(req.gains, params, req.loads, req.gamma, weight=req.weight, extra_delay=req.extra_delay)
    chosen, chosen_a = req.gains, given
    searched = None
    if req.search:
        g, a = search_gains(params, req.loads, weight=req.weight, extra_delay=req.extra_delay,
                            hf_gain_max_v_per_count=req.hf_gain_max, progress=progress)
        searched = a
        chosen = g
        chosen_a = assess(g, params, req.loads, max(a.gamma_min_pointwise * 1.001, 1e-6), weight=req.weight,
                          extra_delay=req.extra_delay)
    # Findings that a wrong assumption would hide: the other weight, the other gain scale, the
    # other amplifier reading.
    other_weight = "thesis" if req.weight == "exact" else "exact"
    variants = {
        f"weight {other_weight}": assess(chosen, params, req.loads, req.gamma, weight=other_weight,
                                         extra_delay=req.extra_delay),
        f"gain scale {4.0 if params.gain_scale != 4.0 else 1.0:g}": assess(
            chosen, replace(params, gain_scale=4.0 if params.gain_scale != 4.0 else 1.0), req.loads, req.gamma,
            weight=req.weight, extra_delay=req.extra_delay),
        "one more sample of delay": assess(chosen, params, req.loads, req.gamma, weight=req.weight,
                                           extra_delay=req.extra_delay + 1),
    }
    if platform.amplifier_gain.given_unit == "A/V":
        alt = replace(params, torque_per_volt=float(platform.amplifier_gain.value),
                      torque_per_volt_note="amplifier gain read as N m/V")
        variants["amplifier gain as N m/V"] = assess(chosen, alt, req.loads, req.gamma, weight=req.weight,
                                                     extra_delay=req.extra_delay)
    if not chosen_a.discrete["stable"]:
        raise YtgenError(
            f"gains KP {chosen.kp:g}, KD {chosen.kd:g} give an unstable sampled loop at "
            f"{chosen_a.discrete['worst_mass_kg']:g} kg (closed-loop pole radius {chosen_a.discrete['worst_radius']:.3f}, "
            f"{req.extra_delay} extra sample(s) of delay, gain scale {params.gain_scale:g}); lower the gains or use --search")
    checks = [time_domain_check(chosen, params, m, extra_delay=req.extra_delay) for m in (req.loads.minimum,
                                                                                          req.loads.maximum)]
    warnings = []
    if searched is not None:
        # The search ranks by gamma; say so when its gains track worse than the requested ones.
        before = [time_domain_check(req.gains, params, m, extra_delay=req.extra_delay)
                  for m in (req.loads.minimum, req.loads.maximum)]
        for b, c in zip(before, checks, strict=True):
            if c["energy_ratio"] > b["energy_ratio"] * 1.01:
                warnings.append(f"the searched gains KP {chosen.kp:g}, KD {chosen.kd:g} track worse in the time domain "
                                f"than the requested KP {req.gains.kp:g}, KD {req.gains.kd:g} at {c['mass_kg']:g} kg "
                                f"(error/input energy {c['energy_ratio']:.4f} against {b['energy_ratio']:.4f}): "
                                "a better gamma is not a smaller following error")
    readings = thesis_readings(chosen, params, platform, req)
    summary = {
        "schema": "ytgen-tune/1",
        "ytgen_version": __version__,
        "platform": {"name": platform.name, "sha256": platform.sha256},
        "card_profile": {"name": profile.name, "sha256": profile.sha256,
                         "gain_scale": {"value": params.gain_scale, "status": profile.limit("servo.gain_scale").status}},
        "axis": {
            "sample_period_s": params.sample_period_s, "gain_scale": params.gain_scale,
            "dac_v_per_lsb": params.dac_v_per_lsb, "torque_per_volt": params.torque_per_volt,
            "torque_per_volt_note": params.torque_per_volt_note, "torque_per_lsb": params.torque_per_lsb,
            "rotor_inertia": params.rotor_inertia, "screw_inertia": params.screw_inertia,
            "friction": params.friction, "counts_per_rad": params.counts_per_rad,
            "inertia_nominal": float(params.inertia(req.loads.nominal)),
        },
        "loads_kg": {"min": req.loads.minimum, "nominal": req.loads.nominal, "max": req.loads.maximum,
                     "source": req.loads.source},
        "performance_band_rad_s": PERFORMANCE_BAND_RAD_S,
        "requested": given.as_dict(),
        "search": None if searched is None else {"gains": {"kp": chosen.kp, "kd": chosen.kd},
                                                 "gamma_min_pointwise": searched.gamma_min_pointwise,
                                                 "hf_gain_max_v_per_count": req.hf_gain_max},
        "chosen": chosen_a.as_dict(),
        "variants": {k: v.as_dict() for k, v in variants.items()},
        "time_domain": [{k: v for k, v in c.items() if not k.startswith("_")} for c in checks],
        "thesis_readings": readings,
        "warnings": warnings,
    }
    gains_toml = _gains_toml(chosen, chosen_a, req, params)
    lines = _terminal(given, chosen_a, searched, variants, checks, req, params) + readings_lines(readings)
    lines += [f"warning: {w}" for w in warnings]
    report = _report(summary, given, chosen_a, checks, req, params)
    return {"gains.toml": gains_toml, "summary.json": json.dumps(json_ready(summary), indent=2, sort_keys=True) + "\n",
            "report.html": report, "lines": lines, "summary": summary}


#: The thesis's smallest gamma for its gains KP 12.9, KD 290 over 10..80 kg (its section 2.4).
THESIS_GAMMA = 0.014


def thesis_readings(gains: CardGains, params: AxisParameters, platform: Platform, req: TuneRequest) -> list[dict[str, Any]]:
    """The smallest gamma under each reading of the two facts the thesis leaves open, beside its
    1.4 %: the card's gain scale (1 or 4) and the amplifier gain's unit (A/V or N m/V), with the
    thesis's printed weight and the exact one.

    Parameters
    ----------
    gains : CardGains
        The gains assessed.
    params : AxisParameters
        The axis as configured.
    platform : Platform
        For the amplifier gain's value.
    req : TuneRequest
        Loads and delay.

    Returns
    -------
    readings : list of dict
        ``gain_scale``, ``amplifier_unit``, ``weight``, ``gamma_min``, ``robust_stability``,
        ``thesis_gamma`` (1.4 %) and ``ratio_to_thesis`` (gamma_min over it, None where robust
        stability fails): the numbers side by side, no verdict; ``configured`` (this run's reading).
    """
    amp = platform.amplifier_gain
    given = "A/V" if amp.given_unit == "A/V" else "N m/V"
    # A servo file from ytgen identify settles both facts: only its reading is left.
    identified = amp.status in ("measured", "identified")
    out = []
    for scale in ((params.gain_scale,) if identified else (4.0, 1.0)):
        for unit in ((given,) if identified else ("A/V", "N m/V")):
            # The file's number read in this unit: A/V through the motor's torque constant.
            torque = float(amp.value) * (platform.motor_torque_constant_n_m_a if unit == "A/V" else 1.0)
            axis = replace(params, gain_scale=scale, torque_per_volt=torque)
            for weight in ("thesis", "exact"):
                a = assess(gains, axis, req.loads, req.gamma, weight=weight, extra_delay=req.extra_delay)
                g = a.gamma_min_pointwise
                out.append({"gain_scale": scale, "amplifier_unit": unit, "weight": weight, "gamma_min": g,
                            "robust_stability": bool(a.robust_stability), "rs_peak": a.rs_peak,
                            "thesis_gamma": THESIS_GAMMA,
                            "ratio_to_thesis": float(g / THESIS_GAMMA) if np.isfinite(g) else None,
                            "configured": (scale, unit, weight) == (params.gain_scale, given, req.weight),
                            "identified": identified})
    return out


def readings_lines(readings: list[dict[str, Any]]) -> list[str]:
    """Why this gamma differs from the thesis's 1.4 %, one line per reading and a conclusion."""
    if readings and readings[0].get("identified"):
        out = [(f"the thesis's gamma {THESIS_GAMMA:.1%} against the identified model (servo file: gain scale and "
                "amplifier constant measured):")]
    else:
        out = [f"the thesis's gamma {THESIS_GAMMA:.1%} under each reading of the facts it leaves open:"]
    for r in readings:
        g = r["gamma_min"]
        val = (f"{g:.2%} against the thesis's {THESIS_GAMMA:.2%} ({r['ratio_to_thesis']:.3f} times)"
               if np.isfinite(g) else f"none (robust stability fails, |W T0| peaks at {r['rs_peak']:.2f})")
        out.append(f"  gain scale {r['gain_scale']:g}, amplifier {r['amplifier_unit']:<5}, {r['weight']:<6} weight: "
                   f"gamma {val}{'  (this run)' if r['configured'] else ''}")
    finite = [r for r in readings if r["ratio_to_thesis"] is not None]
    if finite:
        near = min(finite, key=lambda r: abs(math.log(r["ratio_to_thesis"])))
        out.append(f"  nearest the thesis: gain scale {near['gain_scale']:g}, {near['amplifier_unit']}, the "
                   f"{near['weight']} weight, gamma {near['gamma_min']:.2%} against {THESIS_GAMMA:.2%} "
                   f"({near['ratio_to_thesis']:.3f} times); the exact weight bounds the light-load side the printed "
                   "one misses, and a gain scale of 1 (the thesis's own K_D conversion) gives a quarter of the loop gain")
    else:
        out.append("  robust stability fails under every reading: there is no gamma to set beside the thesis's")
    return out


def _gains_toml(g: CardGains, a: Assessment, req: TuneRequest, params: AxisParameters) -> str:
    status = "tuned" if req.search else "thesis" if (g.kp, g.kd) == (12.9, 290.0) else "tuned"
    gamma = a.gamma_min_pointwise
    note = (f"robust PD for {req.loads.minimum:g}..{req.loads.maximum:g} kg, {req.weight} weight, "
            f"gamma_min {gamma:.4g}" if np.isfinite(gamma) else "robust performance not met")
    return (
        "# Servo gains in card units, written by ytgen tune. Format: docs/compile.md (gains file).\n"
        f"# Physical loop gain: {a.loop_gain_v_per_count:.4g} V per count of error "
        f"(gain scale {params.gain_scale:g}); noise gain at Nyquist {a.hf_gain_v_per_count:.4g} V per count.\n"
        "schema = \"ytgen-gains/1\"\n"
        f"description = \"{note}\"\n\n[gains]\n"
        f"kp = {{ value = {g.kp!r}, unit = \"1\", status = \"{status}\", note = \"{note}\" }}\n"
        f"kd = {{ value = {g.kd!r}, unit = \"1\", status = \"{status}\", note = \"{note}\" }}\n"
        f"ki = {{ value = {g.ki!r}, unit = \"1\", status = \"{status}\", note = \"no integral action\" }}\n\n"
        "[protection]\n"
        f"error_limit = {{ value = {req.error_limit_counts}, unit = \"counts\", status = \"estimate\", "
        "note = \"carried over from the gains file given to ytgen tune\" }\n\n[tuning]\n"
        f"weight = \"{req.weight}\"\nmass_min_kg = {req.loads.minimum!r}\nmass_max_kg = {req.loads.maximum!r}\n"
        f"gamma_min_pointwise = {gamma if np.isfinite(gamma) else -1.0!r}\n"
        f"robust_stability = {str(a.robust_stability).lower()}\n"
        f"discrete_worst_pole_radius = {a.discrete['worst_radius']!r}\n"
    )


def _terminal(given: Assessment, chosen: Assessment, searched: Assessment | None, variants: dict[str, Assessment],
              checks: list[dict[str, Any]], req: TuneRequest, params: AxisParameters) -> list[str]:
    def line(label: str, a: Assessment) -> str:
        return (f"{label:<28} KP {a.gains.kp:<8g} KD {a.gains.kd:<8g} RS peak {a.rs_peak:6.3f}  "
                f"gamma_min {a.gamma_min_pointwise:.4f} (conservative {a.gamma_min_conservative:.4f})  "
                f"discrete radius {a.discrete['worst_radius']:.4f}")

    out = [(f"loads {req.loads.minimum:g}..{req.loads.maximum:g} kg ({req.loads.source}), weight {req.weight}, "
           f"gain scale {params.gain_scale:g}, torque per volt {params.torque_per_volt:.4g} N m/V"),
           line("requested gains", given),
           (f"  at gamma {req.gamma:g}: robust stability {'met' if given.robust_stability else 'NOT met'}, "
           f"robust performance {'met' if given.robust_performance else 'NOT met'} "
           f"(pointwise peak {given.rp_pointwise_peak:.3f}, conservative {given.rp_conservative:.3f})")]
    if searched is not None:
        out.append(line("searched gains", chosen))
    for k, v in variants.items():
        out.append(line(f"  if {k}", v))
    for c in checks:
        out.append(f"  time domain at {c['mass_kg']:g} kg: error/input energy {c['energy_ratio']:.4f}, "
                   f"peak error {c['peak_error_counts']:.0f} counts, peak DAC {c['peak_dac_v']:.2f} V")
    return out


def _report(summary: dict[str, Any], given: Assessment, chosen: Assessment, checks: list[dict[str, Any]],
            req: TuneRequest, params: AxisParameters) -> str:
    parts = [(f"<p>Axis: {html.escape(params.torque_per_volt_note)}; gain scale {params.gain_scale:g}; "
             f"loads {req.loads.minimum:g} to {req.loads.maximum:g} kg ({html.escape(req.loads.source)}).</p>")]
    for label, a in (("Requested gains", given), ("Chosen gains", chosen)):
        if label == "Chosen gains" and a is given:
            continue
        c = a.curves
        fig = Figure(figsize=(10, 7), layout="constrained")
        ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
        ax1.loglog(c["w"], c["T0"], label="|T0|")
        ax1.loglog(c["w"], 1.0 / np.maximum(c["W"], 1e-300), label=f"1/|W| ({a.weight} weight)")
        ax1.set_title(f"{label}: robust stability (thesis Figure 2.4)", fontsize=9)
        band = c["w"] <= PERFORMANCE_BAND_RAD_S
        ax2.loglog(c["w"][band], c["S0"][band], label="|S0| up to 12.5 rad/s")
        ax2.axhline(a.gamma, color="tab:green", ls="--", label=f"gamma = {a.gamma:g}")
        if np.isfinite(a.gamma_min_pointwise):
            ax2.axhline(a.gamma_min_pointwise, color="tab:red", ls=":",
                        label=f"smallest gamma (pointwise) = {a.gamma_min_pointwise:.3g}")
        else:
            # No gamma meets robust performance when robust stability fails: say so, draw nothing.
            ax2.text(0.02, 0.92, f"no finite gamma: |W T0| peaks at {a.rs_peak:.3g} > 1, robust stability fails",
                     transform=ax2.transAxes, color="tab:red", fontsize=8, va="top")
        ax2.set_title("robust performance, low band (thesis Figure 2.5a)", fontsize=9)
        ax3.loglog(c["w"], c["WT0"], label="|W T0|")
        ax3.axhline(1.0, color="k", lw=0.8, label="1 (the bound)")
        ax3.set_title("robust performance, all frequencies (thesis Figure 2.5b)", fontsize=9)
        ax3.set_xlabel("frequency (rad/s)")
        ax1.set_ylabel("magnitude (1)")
        ax2.set_ylabel("|S0| (1)")
        ax3.set_ylabel("|W T0| (1)")
        for ax in (ax1, ax2, ax3):
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8, loc="lower right" if ax is not ax1 else "upper right")
        parts.append(f"<h2>{label}: KP {a.gains.kp:g}, KD {a.gains.kd:g}</h2>")
        parts.append(img_tag(fig, label))
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax = fig.subplots()
    for ck in checks:
        ax.plot(ck["_t"], ck["_e"], lw=0.7, label=f"error at {ck['mass_kg']:g} kg")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("error (counts)")
    ax.set_title("time-domain check: band-limited reference up to 12.5 rad/s", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    parts.append("<h2>Time domain</h2>" + img_tag(fig, "time domain"))
    rows = [[k, v["kp"], v["kd"], v["rs_peak"], v["gamma_min_pointwise"], v["gamma_min_conservative"],
             v["discrete"]["worst_radius"]] for k, v in [("requested", summary["requested"]), ("chosen", summary["chosen"]), *list(summary["variants"].items())]]
    parts.append(html_table(["case", "KP", "KD", "RS peak", "gamma_min", "gamma_min (conservative)",
                             "discrete pole radius"], rows, fmt="{:.4g}"))
    readings = summary["thesis_readings"]
    parts.append(f"<h2>Why gamma differs from the thesis's {THESIS_GAMMA:.1%}</h2>")
    parts.append("<p>The thesis leaves open the card's gain scale and the amplifier gain's unit, and prints an "
                 "uncertainty weight that misses the light-load side. The smallest gamma of the chosen gains under "
                 "each reading (none where robust stability fails):</p>")
    parts.append(html_table(["gain scale", "amplifier gain", "weight", "gamma_min", "thesis", "ratio", "|W T0| peak",
                             "this run"],
                            [[r["gain_scale"], r["amplifier_unit"], r["weight"],
                              f"{r['gamma_min']:.2%}" if np.isfinite(r["gamma_min"]) else "none",
                              f"{THESIS_GAMMA:.2%}",
                              f"{r['ratio_to_thesis']:.3f}" if r["ratio_to_thesis"] is not None else "",
                              r["rs_peak"], "yes" if r["configured"] else ""]
                             for r in readings], fmt="{:.3g}"))
    parts.append(f"<p>{html.escape(readings_lines(readings)[-1].strip())}</p>")
    for w in summary["warnings"]:
        parts.append(f'<p class="warn">Warning: {html.escape(w)}</p>')
    return html_page("ytgen tune", "\n".join(parts))
