"""Studies on several cores and on a Dask cluster: speed-up and the cost of a task.

Prints ``BENCH <name> <value> <unit>`` lines, so that a user can size a cluster:

* ``parallel_<where>_task_overhead``: the cost of one trivial task sent to the workers (local
  processes forked from this one; a Dask LocalCluster of local worker processes, when
  ``distributed`` is installed) [ms], after the pool or connection is up;
* ``parallel_<where>_start``: opening the pool or starting the cluster [s];
* ``simulate_all_speedup_<n>jobs``: ``simulate`` of the combined sequence with every algorithm
  (cwa, ssc, ssc-cascade, mpc, mpc-causal) on n local processes against one [x];
* ``tune_cueing_speedup_<n>jobs``: ``tune-cueing`` of the SSC, three training motions, one held
  out, 20 evaluations, n local processes against one [x] (``tune_cueing_one_motion_...``: one
  training motion, where the parallelism comes from scoring each search step's candidate points
  together);
* ``cores``: the cores this process may use.

The outputs of every parallel run are compared with the serial run's and must be equal.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

import json

from yterm_gen import api
from yterm_gen.parallel import TaskRunner, local_cores


def _noop(x: int) -> int:
    return x


def overhead(runner: TaskRunner, label: str) -> None:
    t0 = time.perf_counter()
    runner.map(_noop, [0, 1])
    start = time.perf_counter() - t0
    n = 400
    t0 = time.perf_counter()
    runner.map(_noop, list(range(n)))
    per = (time.perf_counter() - t0) / n
    print(f"BENCH parallel_{label}_start {start:.3f} s")
    print(f"BENCH parallel_{label}_task_overhead {1e3 * per:.3f} ms")


def tune(jobs: int, train_names: tuple[str, ...] = ("tm1", "tm2", "braking")) -> tuple[float, str]:
    from cueing.motion import STANDARD_MOTIONS
    from yterm_gen.cueing_tune import tune as run_tune
    from yterm_gen.platform import load_platform
    from yterm_gen.resources import default_platform_path

    plat = load_platform(default_platform_path())
    config = api.simulation_config(cueing_params={"ssc": None})
    train = [STANDARD_MOTIONS[m]() for m in train_names]
    hold = [STANDARD_MOTIONS["lane-change"]()]
    t0 = time.perf_counter()
    with TaskRunner(jobs) as runner:
        result = run_tune("ssc", train, hold, config, plat, ceiling=0.9, max_evaluations=20, runner=runner)
    return time.perf_counter() - t0, result["file_text"] + json.dumps(result["report"], sort_keys=True)


def simulate_all(jobs: int) -> tuple[float, str]:
    t0 = time.perf_counter()
    sim = api.simulate("combined", ("cwa", "ssc", "ssc-cascade", "mpc", "mpc-causal"), jobs=jobs)
    return time.perf_counter() - t0, json.dumps(sim.summary, sort_keys=True)


def main() -> None:
    cores = local_cores()
    print(f"BENCH cores {cores} cores")
    with TaskRunner(cores) as runner:
        overhead(runner, "local")
    try:
        from distributed import LocalCluster
    except ImportError:
        print("# distributed not installed; pip install '.[dask]' to measure a Dask cluster")
    else:
        t0 = time.perf_counter()
        with LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=40) as lc:
            up = time.perf_counter() - t0
            print(f"BENCH parallel_dask_cluster_start {up:.2f} s")
            with TaskRunner(scheduler=lc.scheduler_address) as runner:
                overhead(runner, "dask")
    def tune_one(jobs: int) -> tuple[float, str]:
        return tune(jobs, ("tm1",))

    for name, fn in (("simulate_all", simulate_all), ("tune_cueing", tune), ("tune_cueing_one_motion", tune_one)):
        serial, ref = fn(1)
        for jobs in sorted({2, cores, 4}):
            t, out = fn(jobs)
            if out != ref:
                raise SystemExit(f"{name} with {jobs} jobs differs from the serial run")
            print(f"BENCH {name}_speedup_{jobs}jobs {serial / t:.2f} x")
        print(f"BENCH {name}_serial_seconds {serial:.2f} s")


if __name__ == "__main__":
    main()
