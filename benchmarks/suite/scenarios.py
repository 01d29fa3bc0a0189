"""The scenarios section: the paper's kernels before and after, and a user's plant's cost.

Two measurements, each in fresh processes whose timings are interleaved repeat by repeat and
reported as medians (the load average beside them):

- *The paper's scenario, before and after* (only with ``--baseline CHECKOUT``): the batched
  kernel (L = ``DEFAULT_LANES``, 128 runs) and the per-run kernel (8 runs) of every paper
  architecture on the benchmark plant (seed 0, n = 10, dt = 1e-3, σ_e = 5, as in the kernel
  timings), once with this checkout's ``resnet_mc`` and once with the baseline's (a checkout
  of an earlier commit: its ``kernels/`` and ``pipeline/`` folders), one process per tree
  and repeat. The ratio after / before is the change in µs per simulated step.
- *A user's plant* (Lorenz, ``studies/plants/lorenz.py``, n = 3) against the built-in random
  basis at the same n: the batched kernel of the same network (the paper's ResNet, 10
  blocks of width 10, and the shallow-100 net) in the same process, interleaved; and the
  first call of the user's kernel in two fresh processes sharing a private Numba cache
  folder: the first with the folder empty (*cold cache*: the kernel compiles, once per
  install), the second with the folder as the first left it (*warm cache*: the kernel is
  loaded, only the small C callback of the user's function compiles; what every later
  process pays), and the next call in the same process (it reuses both).

``bench.py --only scenarios [--baseline CHECKOUT]`` runs it; the measuring processes run
this module as ``python -m suite.scenarios --probe paper|user JSON-ARGS``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from resnet_mc.kernels import DEFAULT_LANES

from .config import PAPER_ARCHITECTURES, ROOT, Config, log
from .environment import CALLER_ENV, package_of
from .machine import git_revision, load_average
from .tables import fmt, md_table

LORENZ = ROOT / "studies" / "plants" / "lorenz.py"
USER_NETWORKS = {"resnet": ("resnet", {"blocks": 10, "hidden_layers": 1, "width": 10}),
                 "shallow-100": ("shallow", {"width": 100})}
GAINS = {"dt": 1e-3, "sigma_e": 5.0, "sigma_s": 2.0, "gamma": 1.0}
PAPER_BATCHED_RUNS, PAPER_PER_RUN_RUNS = 128, 8
USER_RUNS = 128
#: The user plant's cases: the user's plant, and the built-in random basis at the same n.
CASES = ("user", "basis")

#: What the before/after table says when no baseline was given.
NO_BASELINE = ("Not measured: it needs a checkout of an earlier commit, e.g. "
               "`git worktree add ../old <commit>` then "
               "`make bench BENCH_ARGS=\"--baseline ../old\"`.")


# ---- in the measuring process --------------------------------------------------------------

def _paper_timings(steps: int, batched_runs: int, per_run_runs: int) -> dict[str, float]:
    """µs per simulated step of each paper architecture, batched and per-run (one timing)."""
    from resnet_mc.kernels import network_layout, simulate
    from resnet_mc.pipeline.randomness import draw_plant, initial_weights

    plant = draw_plant(0, 10)
    out: dict[str, float] = {}
    for arch in PAPER_ARCHITECTURES:
        layout = network_layout(arch.kind, 10, **arch.layout)
        theta0 = initial_weights(range(batched_runs), layout.n_weights, 0.05)
        for method, runs in (("batched", batched_runs), ("per-run", per_run_runs)):
            simulate(layout, plant.A, plant.x0, plant.omega, theta0[:1], n_steps=2,
                     method=method, **GAINS)  # loads (or compiles) the kernel
            start = time.perf_counter()
            metrics = simulate(layout, plant.A, plant.x0, plant.omega, theta0[:runs],
                               n_steps=steps, method=method, **GAINS)
            out[f"{arch.name}/{method}"] = ((time.perf_counter() - start)
                                            / int(metrics.steps.sum()) * 1e6)
    return out


def _user_timings(steps: int, runs: int, repeats: int, networks: Sequence[str],
                  cases: Sequence[str]) -> dict[str, Any]:
    """The first and second call of each case's kernel, then µs per step of each case
    (``repeats`` timings, none for 0); ``cases`` among ``user`` and ``basis``."""
    import numpy as np

    from resnet_mc.kernels import Scenario, network_layout, simulate
    from resnet_mc.pipeline.randomness import draw_plant, initial_weights
    from resnet_mc.pipeline.study.user_code import parameters, read_module

    drift = read_module(LORENZ.parent, LORENZ.name, "drift").compiled()
    params = parameters((("sigma", 10.0), ("rho", 28.0), ("beta", 8.0 / 3.0)))
    basis = draw_plant(0, 3)
    x0, omega = np.array([0.0, 1.0, 0.0]), np.array([1.0, 1.0, 2.0])
    every_case = {"user": (None, Scenario(drift=drift, params=params)),
                  "basis": (basis.A, None)}
    cases = {case: every_case[case] for case in cases}
    out: dict[str, Any] = {"first_call_s": {}, "warm_call_s": {}, "us_per_step": {}}
    layouts = {name: network_layout(USER_NETWORKS[name][0], 3, **USER_NETWORKS[name][1])
               for name in networks}
    theta0 = {name: initial_weights(range(runs), lay.n_weights, 0.05)
              for name, lay in layouts.items()}

    def call(name: str, case: str, count: int, n_steps: int) -> tuple[float, int]:
        A, scenario = cases[case]
        start = time.perf_counter()
        metrics = simulate(layouts[name], A, x0, omega, theta0[name][:count], n_steps=n_steps,
                           scenario=scenario, **GAINS)
        return time.perf_counter() - start, int(metrics.steps.sum())

    for name in layouts:
        for case in cases:
            out["first_call_s"][f"{name}/{case}"] = call(name, case, 1, 2)[0]
            out["warm_call_s"][f"{name}/{case}"] = call(name, case, 1, 2)[0]
    samples: dict[str, list[float]] = {}
    for _ in range(repeats):
        for name in layouts:
            for case in cases:
                seconds, taken = call(name, case, runs, steps)
                samples.setdefault(f"{name}/{case}", []).append(seconds / taken * 1e6)
    out["us_per_step"] = {key: statistics.median(v) for key, v in samples.items()}
    return out


def probe(argv: Sequence[str]) -> None:
    """The measuring process: ``--probe paper|user JSON-ARGS``; prints one JSON line."""
    kind, args = argv[0], json.loads(argv[1])
    result = _paper_timings(**args) if kind == "paper" else _user_timings(**args)
    print(json.dumps(result))


# ---- the orchestrating process ----------------------------------------------------------

@dataclass
class ScenariosResult:
    """The section's measurements: µs per simulated step keyed ``arch/method`` (paper) and
    ``network/case`` (user plant, case ``user`` or ``basis``), medians of the repeats.

    ``user`` holds ``us_per_step``; ``first_call_s``, the first call in a process with an
    empty Numba cache (cold cache: it compiles); ``cached_first_call_s``,
    the first call in a process with that cache populated (warm cache: what every later
    process pays); ``warm_call_s``, the next call in that process; each keyed
    ``network/case``."""

    steps: int
    repeats: int
    load_before: str
    load_after: str = ""
    baseline: str | None = None          # the baseline's commit, if one was given
    before: dict[str, float] = field(default_factory=dict)
    after: dict[str, float] = field(default_factory=dict)
    samples: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    user: dict[str, dict[str, float]] = field(default_factory=dict)

    def ratios(self) -> dict[str, float]:
        """After / before of each paper kernel ({} without a baseline)."""
        return {key: self.after[key] / self.before[key] for key in self.before}

    def user_ratio(self, network: str) -> float:
        """The user plant's cost over the built-in basis's, for ``network``."""
        speed = self.user["us_per_step"]
        return speed[f"{network}/user"] / speed[f"{network}/basis"]

    def networks(self) -> list[str]:
        return [key.partition("/")[0] for key in self.user["us_per_step"]
                if key.endswith("/user")]


def _run_probe(kind: str, args: dict[str, Any], package: Path | None,
               numba_cache: str | None = None) -> dict[str, Any]:
    env = dict(CALLER_ENV)
    if numba_cache is not None:  # a private cache folder, its state the measurement's
        env["NUMBA_CACHE_DIR"] = numba_cache
    if package is not None:  # this package before the installed (editable) one
        env["PYTHONPATH"] = os.pathsep.join([str(package), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-m", "suite.scenarios", "--probe", kind,
                           json.dumps(args)], cwd=ROOT / "benchmarks", env=env,
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"the {kind} probe failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def measure_scenarios(config: Config, baseline: Path | None) -> ScenariosResult:
    """Both measurements (the first only with a baseline), interleaved repeat by repeat."""
    steps, repeats = config.scenario_steps, config.scenario_repeats
    result = ScenariosResult(steps, repeats, load_average())
    if baseline is not None:
        result.baseline = git_revision(baseline)
        paper_args = {"steps": steps, "batched_runs": PAPER_BATCHED_RUNS,
                      "per_run_runs": PAPER_PER_RUN_RUNS}
        with tempfile.TemporaryDirectory(prefix="bench-baseline-") as tmp:
            package = package_of(baseline, Path(tmp))
            samples: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
            for rep in range(repeats):
                log(f"scenarios: paper scenario, repeat {rep + 1}/{repeats} (before, after)")
                for label, pkg in (("before", package), ("after", None)):
                    for key, value in _run_probe("paper", paper_args, pkg).items():
                        samples[label].setdefault(key, []).append(value)
        medians = {label: {k: statistics.median(v) for k, v in by_key.items()}
                   for label, by_key in samples.items()}
        result.before, result.after, result.samples = medians["before"], medians["after"], samples
    log("scenarios: a user's plant, with an empty Numba cache (its kernel compiles), then "
        "with that cache (it is loaded)")
    user_args = {"steps": steps, "runs": USER_RUNS, "networks": list(config.user_networks)}
    with tempfile.TemporaryDirectory(prefix="bench-numba-cache-") as empty:
        cache = empty if config.cold_caches else None  # quick: the usual cache
        cold = _run_probe("user", {**user_args, "repeats": 0, "cases": list(CASES)}, None,
                          cache)
        warm = _run_probe("user", {**user_args, "repeats": repeats, "cases": list(CASES)},
                          None, cache)
    result.user = {"us_per_step": warm["us_per_step"], "first_call_s": cold["first_call_s"],
                   "cached_first_call_s": warm["first_call_s"],
                   "warm_call_s": warm["warm_call_s"]}
    result.load_after = load_average()
    return result


def markdown(result: ScenariosResult) -> str:
    """The section's two tables."""
    lines = ["## Scenarios: the paper's kernels, before and after", "",
             f"µs per simulated step, {result.steps} steps, medians of {result.repeats} "
             f"interleaved processes; load average {result.load_before} before the section, "
             f"{result.load_after} after.", ""]
    if result.baseline is None:
        lines.append(NO_BASELINE)
    else:
        lines += [f"Before: the baseline checkout (commit {result.baseline}); after: this "
                  f"one. Batched: L = {DEFAULT_LANES}, {PAPER_BATCHED_RUNS} runs; per-run: "
                  f"{PAPER_PER_RUN_RUNS} runs.", ""]
        ratios = result.ratios()
        lines.append(md_table(("kernel", "before", "after", "after / before"),
                              [[key, fmt(result.before[key], 3), fmt(result.after[key], 3),
                                f"{ratios[key]:.3f}"] for key in result.before]))
    speed, cold = result.user["us_per_step"], result.user["first_call_s"]
    cached, warm = result.user["cached_first_call_s"], result.user["warm_call_s"]
    lines += ["", "## Scenarios: a user's plant (Lorenz) against the random basis, n = 3", "",
              f"Batched kernel, {USER_RUNS} runs. First call in a fresh process: with an "
              "empty Numba cache (cold: the kernels compile, once per install; the basis's "
              "second, with the helpers it shares compiled by then), then with the cache "
              "that left (warm: the kernels are loaded and only the C callback of the user's "
              "function compiles, in every later process); the next call is the one after "
              "in that process.", "",
              md_table(("network", "basis µs/step", "Lorenz µs/step", "Lorenz / basis",
                        "first call s, cold cache (user / basis)",
                        "first call s, warm cache (user / basis)",
                        "next call s (user / basis)"),
                       [[name, fmt(speed[f"{name}/basis"], 3), fmt(speed[f"{name}/user"], 3),
                         f"{result.user_ratio(name):.3f}",
                         f"{cold[f'{name}/user']:.1f} / {cold[f'{name}/basis']:.1f}",
                         f"{cached[f'{name}/user']:.2f} / {cached[f'{name}/basis']:.2f}",
                         f"{warm[f'{name}/user']:.4f} / {warm[f'{name}/basis']:.4f}"]
                        for name in result.networks()])]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # python -m suite.scenarios --probe KIND JSON-ARGS
    probe(sys.argv[2:])
