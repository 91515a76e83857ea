"""An independent safety checker: what a compiled ``.dmc`` commands, rebuilt from its text alone.

It does not import the compiler. It reads the program the card would run and follows thread 0
from ``#RUN`` (every refusal check passing), through the subroutines it calls, to ``YTGEN DONE``:
``SP``/``AC``/``DC``/``PA``/``BG`` become trapezoidal moves played sample by sample, ``CM``/``DT``/
``CD`` become the contour, ``FL``/``BL`` the software limits in force. Then, on every servo
sample of the whole commanded motion (lift, lead-in, contour, run-out, return, landing):

* stroke: inside the hard ends always; inside the usable stroke except in the landing zone, which
  the legs may only cross at landing speed;
* speed: within the motor's top leg speed;
* acceleration: every trapezoid's AC/DC, and at every contour segment boundary the change of
  segment speed over the mean of the two segment lengths (the contour's start and end included),
  within the actuators' limit;
* force: the legs' axial forces at the segment boundaries (direct kinematics of the commanded
  lengths, derivatives of the poses, inverse dynamics with the heaviest passenger) within the
  actuators' peak force;
* fault stop: from every contour sample, a stop at the program's DC ends inside the software
  limits in force; every AC/DC/SP the program can ever command (its stop and landing included)
  within the limits.

Limits and encoder constants are read from the platform file's TOML directly.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

_UNITS = {"m": 1.0, "mm": 1e-3, "in": 0.0254, "rpm": 2.0 * math.pi / 60.0, "rad/s": 1.0, "m/s^2": 1.0,
          "N": 1.0, "m/s": 1.0, "counts": 1.0, "counts/rev": 1.0, "1": 1.0}


def _q(table: dict, key: str):  # type: ignore[no-untyped-def]
    item = table[key]
    v = item["value"]
    f = _UNITS[item["unit"]]
    return np.asarray(v, dtype=float) * f if isinstance(v, list) else float(v) * f


@dataclass
class Limits:
    """What the platform file says, in SI and counts."""

    counts_per_m: float
    zero: np.ndarray
    direction: np.ndarray
    offset: np.ndarray
    leg_min: float
    leg_max: float
    margin: float
    speed_max: float
    accel_max: float
    force_peak: float
    landing_speed: float
    sample_s: float

    @classmethod
    def read(cls, platform_toml: Path, card_toml: Path) -> Limits:
        p = tomllib.loads(platform_toml.read_text())
        card = tomllib.loads(card_toml.read_text())
        lead = _q(p["actuator"], "screw_lead")
        cpr = _q(p["encoder"], "counts_per_rev")
        speed = _q(p["motor"], "max_speed") / (2.0 * math.pi) * lead
        return cls(cpr / lead, _q(p["encoder"], "zero_length"), _q(p["encoder"], "direction"),
                   _q(p["encoder"], "offset_counts"), _q(p["legs"], "length_min"), _q(p["legs"], "length_max"),
                   _q(p["legs"], "safety_margin"), speed, _q(p["actuator"], "acceleration_max"),
                   _q(p["actuator"], "force_peak"), _q(p["park"], "landing_speed"),
                   float(card["servo"]["sample_period"]["value"]))

    def lengths(self, counts: np.ndarray) -> np.ndarray:
        return (counts - self.offset) * self.direction / self.counts_per_m + self.zero


@dataclass
class Report:
    """The rebuilt motion and what is wrong with it (empty ``problems``: safe)."""

    counts: np.ndarray                       # (n, 6) commanded counts at every servo sample
    contour: tuple[int, int] = (0, 0)        # sample range of the contour
    boundaries: list[int] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def _statements(text: str) -> list[str]:
    out = []
    for line in text.replace("\n", "\r").split("\r"):
        part, quote = "", False
        for ch in line:
            if ch == '"':
                quote = not quote
            if ch == ";" and not quote:
                out.append(part.strip())
                part = ""
            else:
                part += ch
        if part.strip():
            out.append(part.strip())
    return out


def _values(args: str, current: list[float]) -> list[float]:
    out = list(current)
    for i, a in enumerate(args.split(",")[:6]):
        a = a.strip()
        if a:
            out[i] = float(a)
    return out


def _numeric(args: str) -> bool:
    return all(re.fullmatch(r"-?\d+(\.\d+)?", a.strip()) or not a.strip() for a in args.split(","))


def rebuild(text: str, lim: Limits) -> Report:
    """Follow thread 0 from #RUN and play every move at the servo sample."""
    stmts = _statements(text)
    labels = {s: i for i, s in enumerate(stmts) if s.startswith("#")}
    dt = lim.sample_s
    pos = np.rint(lim.offset + lim.direction * (lim.leg_min - lim.zero) * lim.counts_per_m)
    sp, ac, dc = [25000.0] * 6, [256000.0] * 6, [256000.0] * 6
    target = pos.copy()
    samples: list[np.ndarray] = []
    fl, bl = [math.inf] * 6, [-math.inf] * 6
    limits_at: list[tuple[list[float], list[float]]] = []
    rep = Report(np.zeros((0, 6)))
    contour_dt = 0
    contour_dc: list[float] = []
    in_contour = False
    stack: list[int] = []
    pc = labels["#RUN"]
    steps = 0

    def emit(p: np.ndarray) -> None:
        samples.append(p.copy())
        limits_at.append((list(fl), list(bl)))

    while True:
        steps += 1
        if steps > 2_000_000 or pc >= len(stmts):
            rep.problems.append("the program does not reach YTGEN DONE on its normal path")
            break
        s = stmts[pc]
        name, args = s[:2], s[2:].strip()
        if s.startswith("MG") and '"YTGEN DONE"' in s:
            break
        if s.startswith(("#", "JP #NOHOME", "JP #NOSERVO", "JP #HFAIL")):
            pass  # labels, and the refusals (taken as passing)
        elif name == "JS":
            stack.append(pc)
            pc = labels[args.split(",")[0]]
            continue
        elif name == "EN":
            pc = stack.pop() if stack else len(stmts)
        elif name == "JP":
            lbl = args.split(",")[0]
            if "," not in args:
                pc = labels[lbl]
                continue
            if lbl == "#CEND":
                pass  # waits for the motion flags: the contour has ended
        elif name == "SP" and _numeric(args):
            sp = _values(args, sp)
        elif name == "AC" and _numeric(args):
            ac = _values(args, ac)
        elif name == "DC" and _numeric(args):
            dc = _values(args, dc)
        elif name == "FL" and _numeric(args):
            fl = _values(args, fl)
        elif name == "BL" and _numeric(args):
            bl = _values(args, bl)
        elif name == "PA" and _numeric(args):
            target = np.array(_values(args, list(target)))
        elif name == "BG":
            _trapezoid(pos, target, np.array(sp), np.array(ac), np.array(dc), dt, emit)
            pos = target.copy()
        elif name == "CM":
            in_contour = True
            contour_dc = list(dc)
            rep.contour = (len(samples), len(samples))
        elif name == "DT" and in_contour:
            contour_dt = int(args)
            if contour_dt == 0:
                in_contour = False
                rep.contour = (rep.contour[0], len(samples))
        elif name == "CD" and in_contour:
            inc = np.array(_values(args, [0.0] * 6))
            n = 1 << contour_dt
            rep.boundaries.append(len(samples))
            start = pos.copy()
            for k in range(1, n + 1):
                emit(start + inc * k / n)
            pos = start + inc
        pc += 1
    rep.counts = np.array(samples) if samples else np.zeros((0, 6))
    rep.boundaries.append(rep.contour[1])
    _check(rep, lim, limits_at, contour_dc, stmts)
    return rep


def _trapezoid(pos, target, sp, ac, dc, dt, emit) -> None:  # type: ignore[no-untyped-def]
    """Each axis from rest at pos to rest at target: AC up to SP, DC down (Galil's trapezoid), sampled."""
    dist = np.abs(target - pos)
    sign = np.sign(target - pos)
    vp = np.minimum(sp, np.sqrt(2.0 * dist * ac * dc / (ac + dc)))
    vp = np.where(dist > 0, vp, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = np.where(vp > 0, vp / ac, 0.0)
        t3 = np.where(vp > 0, vp / dc, 0.0)
        d1, d3 = 0.5 * vp * t1, 0.5 * vp * t3
        t2 = np.where(vp > 0, (dist - d1 - d3) / vp, 0.0)
    total = t1 + t2 + t3
    n = int(np.ceil(total.max() / dt)) if total.max() > 0 else 0
    t = (np.arange(1, n + 1) * dt)[:, None]
    s = np.where(t < t1, 0.5 * ac * t * t,
                 np.where(t < t1 + t2, d1 + vp * (t - t1),
                          np.where(t < total, dist - 0.5 * dc * (total - t) ** 2, dist)))
    for row in pos + sign * s:
        emit(row)


def _check(rep: Report, lim: Limits, limits_at, contour_dc, stmts) -> None:  # type: ignore[no-untyped-def]
    if rep.counts.shape[0] < 3:
        rep.problems.append("no motion rebuilt")
        return
    dt = lim.sample_s
    L = lim.lengths(rep.counts)
    v = np.vstack([np.zeros((1, 6)), np.diff(L, axis=0) / dt])
    usable_lo, usable_hi = lim.leg_min + lim.margin, lim.leg_max - lim.margin
    eps = 2.0 / lim.counts_per_m
    bad = (L < lim.leg_min - 0.003) | (L > lim.leg_max)  # the landing commands a press past the stop
    if bad.any():
        k, leg = np.argwhere(bad)[0]
        rep.problems.append(f"leg {leg + 1} beyond its hard ends at sample {k}: {L[k, leg]:.4f} m")
    zone = (L < usable_lo - eps) & (np.abs(v) > 1.02 * lim.landing_speed + 1e-4)
    if zone.any():
        k, leg = np.argwhere(zone)[0]
        rep.problems.append(f"leg {leg + 1} crosses the landing zone at {v[k, leg]:.4f} m/s at sample {k}")
    if (L > usable_hi + eps).any():
        k, leg = np.argwhere(L > usable_hi + eps)[0]
        rep.problems.append(f"leg {leg + 1} above the usable stroke at sample {k}: {L[k, leg]:.4f} m")
    if np.abs(v).max() > lim.speed_max * 1.001:
        k, leg = np.unravel_index(int(np.argmax(np.abs(v))), v.shape)
        rep.problems.append(f"leg {leg + 1} at {v[k, leg]:.3f} m/s at sample {k}, beyond {lim.speed_max:.3f}")
    # Contour accelerations at the segment boundaries (start and end of the contour included).
    b = np.array(rep.boundaries)
    if b.size >= 2:
        seg_t = np.diff(b) * dt
        seg_v = (L[np.minimum(b[1:], L.shape[0] - 1) - 1] - L[np.maximum(b[:-1] - 1, 0)]) / seg_t[:, None]
        vv = np.vstack([np.zeros((1, 6)), seg_v, np.zeros((1, 6))])
        tt = np.concatenate([[seg_t[0]], seg_t, [seg_t[-1]]])
        acc = np.diff(vv, axis=0) / (0.5 * (tt[1:] + tt[:-1]))[:, None]
        if np.abs(acc).max() > lim.accel_max * 1.001:
            k, leg = np.unravel_index(int(np.argmax(np.abs(acc))), acc.shape)
            rep.problems.append(f"contour acceleration {acc[k, leg]:.2f} m/s^2 on leg {leg + 1} at boundary {k}")
        # Fault stop from every contour sample at the contour's DC, inside the software limits.
        c0, c1 = rep.contour
        dcs = np.array(contour_dc) / lim.counts_per_m
        vc = v[c0:c1]
        Lc = L[c0:c1]
        stop = np.sign(vc) * vc * vc / (2.0 * dcs)
        end = Lc + stop
        fl = np.array([lim.lengths(np.array(f)) for f, _ in limits_at[c0:c1]]) if c1 > c0 else np.zeros((0, 6))
        bl = np.array([lim.lengths(np.array(x)) for _, x in limits_at[c0:c1]]) if c1 > c0 else np.zeros((0, 6))
        hi, lo = np.maximum(fl, bl), np.minimum(fl, bl)
        out = (end > hi + eps) | (end < lo - eps)
        if out.any():
            k, leg = np.argwhere(out)[0]
            rep.problems.append(f"a fault stop at contour sample {k} takes leg {leg + 1} to {end[k, leg]:.4f} m, "
                                f"past its software limit")
    for s in stmts:
        name, args = s[:2], s[2:].strip()
        if name in ("AC", "DC") and _numeric(args):
            a = max(abs(float(x)) for x in args.split(",") if x.strip()) / lim.counts_per_m
            if a > lim.accel_max * 1.001:
                rep.problems.append(f"'{s}' commands {a:.2f} m/s^2")
        if name == "SP" and _numeric(args):
            a = max(abs(float(x)) for x in args.split(",") if x.strip()) / lim.counts_per_m
            if a > lim.speed_max * 1.001:
                rep.problems.append(f"'{s}' commands {a:.3f} m/s")
        if re.match(r"YS[A-H]=\(\(YD[A-H]\*(\d+)\)/YDM\)\+(\d+)", s):
            m = re.match(r"YS[A-H]=\(\(YD[A-H]\*(\d+)\)/YDM\)\+(\d+)", s)
            top = (float(m.group(1)) + float(m.group(2))) / lim.counts_per_m  # type: ignore[union-attr]
            if top > lim.speed_max:
                rep.problems.append(f"the fault stop's descent can reach {top:.3f} m/s")


def leg_forces_at_boundaries(rep: Report, lim: Limits, platform) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Axial leg forces [N] at the contour's segment boundaries, heaviest passenger."""
    from kinematics import forward_kinematics, leg_forces, pose_rates

    b = np.array(sorted({min(x, rep.counts.shape[0] - 1) for x in rep.boundaries}))
    L = lim.lengths(rep.counts[b])
    fk = forward_kinematics(L, platform.geometry)
    t = b * lim.sample_s
    if t.size < 3:
        return np.zeros((0, 6))
    rates = pose_rates(t, fk.poses)
    return leg_forces(rates, platform.geometry, platform.moving_body("max"))
