"""``ytgen tune-cueing``: cueing parameters searched on the thesis's indicators.

The thesis's future work: tune the cueing parameters by the indicators instead of by hand. The
objective, per training motion, is the one every ytgen figure ranks by
(:func:`cueing.indicators.objective`, docs/cueing.md): the otolith and canal totals, in which
missing and spurious cues count (``MAG_TOTAL = alpha (MAG_false + MAG_spurious + MAG_missing) +
MAG_scaled``, ``VAR_TOTAL`` likewise with ``beta``), MAG and VAR each against a platform standing
still. The search minimises it divided by the untuned parameters' value on that motion: 1.0 is the
starting point and lower is better. A run whose peak stroke use exceeds the ceiling is penalised in
proportion to the excess; a run the platform's limits refuse counts as 10. Over the training
motions the worst one leads (plus a tenth of the mean's change), so that one motion's large gain
cannot buy another's loss.

The search varies a few parameters of the algorithm's file (``TUNABLE``) by multipliers on their
file values, in log space within [1/R, R] (R = 4 unless given), with Nelder-Mead (scipy): the objective is noisy at
class boundaries and has no useful gradient. The result is judged on motions held out of the
training. Every evaluation writes a parameter file and loads it through the same validation as
``simulate`` and ``compile``, so what is tuned is what they will read.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from cueing.indicators import organ_totals
from cueing.motion import VehicleMotion
from yterm_gen.config import read_toml, toml_value
from yterm_gen.cueing_config import params_path
from yterm_gen.errors import ConfigError, InputError, LimitError
from yterm_gen.parallel import TaskRunner
from yterm_gen.platform import Platform
from yterm_gen.simulate import SimulationConfig, objective_of, simulate, still_totals

#: Parameters searched, per algorithm: bandwidths and gains of each channel.
TUNABLE = {
    "cwa": ("trans_wn", "trans_wb", "tilt_wn", "rot_wn"),
    "ssc": ("trans_gain", "trans_hp_wn", "washout_wn", "tilt_bandwidth", "rot_gain"),
    "mpc": ("false_weight", "excess_quadratic", "weight_jerk", "weight_position", "weight_force"),
}
#: Default search range of the multipliers: 1/4 .. 4.
DEFAULT_RANGE = 4.0


@dataclass(frozen=True)
class Score:
    """Totals of one algorithm on one motion."""

    mag_oto: float
    var_oto: float
    mag_scc: float
    var_scc: float
    peak_stroke_use: float
    objective: float

    def as_dict(self) -> dict[str, float]:
        """JSON-ready fields."""
        return {"otolith_MAG_TOTAL": self.mag_oto, "otolith_VAR_TOTAL": self.var_oto,
                "canal_MAG_TOTAL": self.mag_scc, "canal_VAR_TOTAL": self.var_scc,
                "peak_stroke_use": self.peak_stroke_use, "objective": self.objective}


def param_file_text(algorithm: str, base: Path, multipliers: dict[str, float], note: str) -> str:
    """The parameter file ``base`` with the tuned keys multiplied (status ``tuned``)."""
    raw = read_toml(base)
    out = [f"# {algorithm} parameters tuned by ytgen tune-cueing from {base.name}; {note}",
           f"schema = {toml_value(raw['schema'])}", f"algorithm = {toml_value(raw['algorithm'])}", "", "[parameters]"]
    for key, q in raw["parameters"].items():
        q = dict(q)
        if key in multipliers:
            v = np.asarray(q["value"], dtype=np.float64) * multipliers[key]
            q["value"] = [round(float(x), 6) for x in v] if v.ndim else round(float(v), 6)
            q["status"] = "tuned"
            q["note"] = f"{multipliers[key]:.4f} x the value of {base.name}"
        out.append(f"{key} = {toml_value(q)}")
    return "\n".join(out) + "\n"


def score(algorithm: str, motion: VehicleMotion, config: SimulationConfig, platform: Platform,
          param_file: Path | None, stills: dict[str, dict[str, dict[str, float]]] | None = None) -> Score | None:
    """Totals of one run, or None when the platform's limits refuse it. ``stills`` caches, per
    motion name, the totals of a platform standing still (the objective's divisor)."""
    cfg = replace(config, param_files={**config.param_files, algorithm: param_file})
    try:
        res = simulate(motion, [algorithm], cfg, platform)[0]
    except ConfigError:
        raise  # a broken parameter file is its own error, never "leaves the limits"
    except (LimitError, InputError):
        return None
    t = organ_totals(res.scores, config.alpha, config.beta)
    still = stills.get(motion.name) if stills is not None else None
    if still is None:
        still = still_totals(res.run, config)
        if stills is not None:
            stills[motion.name] = still
    return Score(t["otolith"]["MAG_TOTAL"], t["otolith"]["VAR_TOTAL"], t["canal"]["MAG_TOTAL"],
                 t["canal"]["VAR_TOTAL"], float(res.stroke_use.max()), objective_of(res, config, still, t))


#: One scoring task: algorithm, motion, settings, platform, the parameter file (a path, or a
#: file's text for a trial) and the still platform's totals on that motion (None: compute them).
ScoreTask = tuple[str, VehicleMotion, SimulationConfig, Platform, "Path | str", "dict[str, dict[str, float]] | None"]


def score_task(task: ScoreTask) -> tuple[Score | None, dict[str, dict[str, float]]]:
    """Run one scoring task (where a :class:`~yterm_gen.parallel.TaskRunner` sends it); return
    the score and the still platform's totals on the motion."""
    algorithm, motion, config, platform, param, still = task
    stills = {} if still is None else {motion.name: still}
    if isinstance(param, str):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"{algorithm}.toml"
            path.write_text(param)
            result = score(algorithm, motion, config, platform, path, stills)
    else:
        result = score(algorithm, motion, config, platform, param, stills)
    return result, stills.get(motion.name, still or {})


def relative(s: Score | None, base: Score, ceiling: float) -> float:
    """The objective of one run against the untuned run on the same motion (1 = no change)."""
    if s is None:
        return 10.0
    value = s.objective / base.objective if base.objective > 0 else (1.0 if s.objective == 0 else 10.0)
    return value + 10.0 * max(0.0, s.peak_stroke_use - ceiling)


def tune(algorithm: str, train: list[VehicleMotion], holdout: list[VehicleMotion], config: SimulationConfig,
         platform: Platform, *, ceiling: float, max_evaluations: int = 60,
         search_range: float = DEFAULT_RANGE,
         progress: Callable[[str, float, str], None] | None = None,
         runner: TaskRunner | None = None) -> dict[str, Any]:
    """Search the algorithm's parameters on ``train``; report on ``train`` and ``holdout``.

    Parameters
    ----------
    algorithm : str
        ``cwa``, ``ssc`` or ``mpc``.
    train, holdout : list of VehicleMotion
        Training and held-out motions.
    config : SimulationConfig
        Rate, model, margins and weights; ``param_files`` gives the starting file.
    platform : Platform
        Limits.
    ceiling : float
        Largest peak stroke use allowed.
    max_evaluations : int
        Nelder-Mead budget (objective evaluations).
    search_range : float
        Multipliers are searched within ``1/search_range .. search_range``.
    progress : callable, optional
        Called as ``progress(step, fraction, detail)`` after each evaluation of the search and
        when each phase (baseline, search, judging) is done.
    runner : TaskRunner, optional
        Where the motions of each evaluation are scored (default: in this process); the result
        is the same wherever they run.

    Returns
    -------
    result : dict
        ``file_text`` (the tuned parameter file) and the JSON-ready report.
    """
    bound = math.log(search_range)
    base_file = params_path(algorithm, config.param_files.get(algorithm))
    keys = TUNABLE[algorithm]
    def tell(step: str, fraction: float, detail: str = "") -> None:
        if progress is not None:
            progress(step, fraction, detail)

    runner = runner or TaskRunner(jobs=1)
    # Per motion: the still platform's totals, computed once, by the baseline's tasks.
    stills: dict[str, dict[str, dict[str, float]]] = {}

    def score_all(param: Path | str, motions: list[VehicleMotion]) -> list[Score | None]:
        tasks = [(algorithm, m, config, platform, param, stills.get(m.name)) for m in motions]
        out = runner.map(score_task, tasks)
        for m, (_, still) in zip(motions, out, strict=True):
            stills.setdefault(m.name, still)
        return [s for s, _ in out]

    base_all = score_all(base_file, train + holdout)
    base_train, base_hold = base_all[:len(train)], base_all[len(train):]
    tell("baseline", 1.0, f"{len(train) + len(holdout)} motions scored with the starting parameters")
    for m, b in zip(train + holdout, base_train + base_hold, strict=True):
        if b is None:
            raise InputError(f"{m.name}: the untuned {algorithm} already leaves the platform's limits; "
                             "nothing to tune from")

    def evaluate(x: np.ndarray, motions: list[VehicleMotion]) -> list[Score | None]:
        mult = {k: math.exp(float(np.clip(v, -bound, bound))) for k, v in zip(keys, x, strict=True)}
        return score_all(param_file_text(algorithm, base_file, mult, "trial"), motions)

    done, best_seen = [0], [math.inf]

    def objective(x: np.ndarray) -> float:
        runs = evaluate(x, train)
        rel = [relative(s, b, ceiling) for s, b in zip(runs, base_train, strict=True)]
        # The worst training motion leads (one motion's large gain must not buy another's loss);
        # a tenth of the mean breaks ties between equally bad worst cases.
        value = float(max(rel) + 0.1 * (np.mean(rel) - 1.0))
        done[0] += 1
        best_seen[0] = min(best_seen[0], value)
        tell("search", min(done[0] / max_evaluations, 0.999),
             f"evaluation {done[0]}/{max_evaluations}, best objective {best_seen[0]:.3f}")
        return value

    x0 = np.zeros(len(keys))
    simplex = np.vstack([x0] + [x0 + 0.4 * np.eye(len(keys))[i] for i in range(len(keys))])
    opt = minimize(objective, x0, method="Nelder-Mead",
                   options={"maxfev": max_evaluations, "initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-4})
    x = np.clip(opt.x, -bound, bound)
    best = objective(x)
    if best >= objective(x0):
        x, best = x0, 1.0  # no improvement found: keep the file's values
    tell("search", 1.0, f"{done[0]} evaluations, objective {best:.3f}")
    tuned_all = evaluate(x, train + holdout)
    tuned_train, tuned_hold = tuned_all[:len(train)], tuned_all[len(train):]
    mult = {k: math.exp(float(v)) for k, v in zip(keys, x, strict=True)}

    def rows(motions: list[VehicleMotion], before: list[Score | None], after: list[Score | None]) -> list[Any]:
        out = []
        for m, b, a in zip(motions, before, after, strict=True):
            assert b is not None
            rel = relative(a, b, ceiling)
            out.append({"motion": m.name, "before": b.as_dict(), "after": None if a is None else a.as_dict(),
                        "objective": rel, "improvement_pct": 100.0 * (1.0 - rel)})
        return out

    report = {
        "schema": "ytgen-tune-cueing/1", "algorithm": algorithm, "start_file": base_file.name,
        "vestibular_model": config.model.name, "weights": {"alpha": config.alpha, "beta": config.beta},
        "stroke_use_ceiling": ceiling, "evaluations": int(opt.nfev), "search_range": search_range,
        "multipliers": mult,
        "train": rows(train, base_train, tuned_train), "holdout": rows(holdout, base_hold, tuned_hold),
    }
    note = (f"train {', '.join(m.name for m in train)}; held out {', '.join(m.name for m in holdout)}; "
            f"model {config.model.name}")
    return {"file_text": param_file_text(algorithm, base_file, mult, note), "report": report}
