"""The lanes section: the batched ResNet's ms per run at L = 8, 16, 32, 64, and the host.

Issue 29's figures of "both kinds of machine": the host's vector width (from its CPU flags),
its one-thread DGEMM rate, and the paper ResNet's batched kernel (n = w = 10, 10 blocks,
P = 2,000, on the benchmark plant, dt = 1e-3, σ_e = 5 as in the kernel timings) at each lane
count, as ms per 10 s run and as a fraction of the DGEMM rate (the flop count of
:func:`.kernels.flop_count`). Each repeat is one fresh process per tree that times every L
once, in an order that reverses from repeat to repeat; with ``--baseline CHECKOUT`` the
baseline's kernel runs in the same rounds. Medians are reported.

Targets (issue 29): 7 ms per run on an AVX-512 host, 12 ms on an AVX2 host (about 25 % of
each host's f64 rate); L = 16, 32 and 64 within 8 % of each other on the AVX2 host it names
(stated: which L is fastest is the host's). The measuring processes run this module as
``python -m suite.lanes --probe JSON-ARGS``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import PAPER_ARCHITECTURES, PAPER_STEPS, ROOT, Config, log, median
from .environment import CALLER_ENV, package_of
from .machine import cpu_info, git_revision, load_average
from .tables import fmt, md_table

LANES: tuple[int, ...] = (8, 16, 32, 64)
#: ms per paper-ResNet run (T = 10 s) by vector width, issue 29.
TARGET_MS = {512: 7.0, 256: 12.0}
#: L = 16, 32, 64 within this of each other on the AVX2 host issue 29 measured (stated here).
LANE_SPREAD = 0.08
GAINS = {"dt": 1e-3, "sigma_e": 5.0, "sigma_s": 2.0, "gamma": 1.0}


def vector_width() -> tuple[int, str]:
    """The widest f64 vector the CPU flags offer: bits and the instruction set's name."""
    flags = cpu_info()[1]
    if "avx512f" in flags:
        return 512, "AVX-512"
    if "avx2" in flags:
        return 256, "AVX2" + (" + FMA" if "fma" in flags else "")
    if "avx" in flags:
        return 256, "AVX"
    return 128, "SSE2"


# ---- in the measuring process --------------------------------------------------------------

def _probe(steps: int, runs: int, lanes: Sequence[int]) -> dict[str, float]:
    """µs per simulated step of the batched ResNet at each L (one timing each, after a call
    that loads or compiles its kernel)."""
    from resnet_mc.kernels import network_layout, simulate
    from resnet_mc.pipeline.randomness import draw_plant, initial_weights

    arch = PAPER_ARCHITECTURES[0]
    plant = draw_plant(0, 10)
    layout = network_layout(arch.kind, 10, **arch.layout)
    theta0 = initial_weights(range(runs), layout.n_weights, 0.05)
    out: dict[str, float] = {}
    for lane in lanes:
        simulate(layout, plant.A, plant.x0, plant.omega, theta0[:1], n_steps=2, lanes=lane,
                 **GAINS)
        start = time.perf_counter()
        metrics = simulate(layout, plant.A, plant.x0, plant.omega, theta0, n_steps=steps,
                           lanes=lane, **GAINS)
        out[str(lane)] = (time.perf_counter() - start) / int(metrics.steps.sum()) * 1e6
    return out


def _run_probe(args: dict[str, Any], package: Path | None) -> dict[str, float]:
    env = dict(CALLER_ENV)
    if package is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(package), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-m", "suite.lanes", "--probe", json.dumps(args)],
                          cwd=ROOT / "benchmarks", env=env, capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"the lanes probe failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# ---- the orchestrating process ----------------------------------------------------------

@dataclass
class LanesResult:
    """ms per 10 s run of the batched ResNet at each L, this tree's and the baseline's."""

    lanes: tuple[int, ...]
    width_bits: int
    isa: str
    dgemm_gflops: float
    flops_per_step: int
    load_before: str
    samples: dict[str, list[float]] = field(default_factory=dict)  # µs per step, by L
    baseline: str | None = None
    baseline_samples: dict[str, list[float]] = field(default_factory=dict)
    load_after: str = ""

    def ms_per_run(self, lane: int, baseline: bool = False) -> float | None:
        got = (self.baseline_samples if baseline else self.samples).get(str(lane))
        return None if not got else median(got) * PAPER_STEPS / 1e3

    def best(self, baseline: bool = False) -> tuple[int, float] | None:
        found = [(lane, ms) for lane in self.lanes
                 if (ms := self.ms_per_run(lane, baseline)) is not None]
        return min(found, key=lambda p: p[1]) if found else None

    def fraction_of_dgemm(self, ms: float) -> float:
        """The kernel's GFLOP/s at ``ms`` per run over the DGEMM rate."""
        return self.flops_per_step * PAPER_STEPS / (ms * 1e-3) / 1e9 / self.dgemm_gflops

    @property
    def target_ms(self) -> float | None:
        return TARGET_MS.get(self.width_bits)


def measure_lanes(config: Config, dgemm_gflops: float, baseline: Path | None = None,
                  lanes: Sequence[int] | None = None) -> LanesResult:
    """Every L in one process per tree and repeat, interleaved; medians. A quick pass: its
    own lane sweep (the default L only, which ``mc warm`` compiles)."""
    from .kernels import flop_count

    lanes = tuple(lanes or (LANES if config.mode == "full" else config.lanes))

    bits, isa = vector_width()
    flops = flop_count(PAPER_ARCHITECTURES[0].build()).total
    result = LanesResult(tuple(lanes), bits, isa, dgemm_gflops, flops, load_average())
    runs = max(config.batched_runs, max(lanes))
    args = {"steps": config.kernel_steps, "runs": runs}
    with tempfile.TemporaryDirectory(prefix="bench-lanes-") as tmp:
        package = None
        if baseline is not None:
            package = package_of(baseline, Path(tmp))
            result.baseline = git_revision(baseline)
        for rep in range(config.repeats):
            order = list(lanes) if rep % 2 == 0 else list(reversed(lanes))
            trees = [(result.samples, None), (result.baseline_samples, package)]
            if package is None:
                trees = trees[:1]
            elif rep % 2:
                trees.reverse()
            for samples, tree in trees:
                log(f"lanes: repeat {rep + 1}/{config.repeats}, "
                    f"{'baseline' if tree is not None else 'this tree'}, L = {order}")
                for lane, us in _run_probe({**args, "lanes": order}, tree).items():
                    samples.setdefault(lane, []).append(us)
    result.load_after = load_average()
    return result


def markdown(result: LanesResult) -> str:
    """The section: the host, then ms per run and the fraction of DGEMM at each L."""
    target = result.target_ms
    rows = []
    for lane in result.lanes:
        ms, before = result.ms_per_run(lane), result.ms_per_run(lane, baseline=True)
        rows.append([f"L = {lane}", fmt(ms), fmt(before) if before is not None else "",
                     f"{before / ms:.2f}×" if before and ms else "",
                     f"{result.fraction_of_dgemm(ms) * 100:.1f} %" if ms else "",
                     fmt(target, 1) if target else "n/a (no target for this width)"])
    best = result.best()
    spread = _spread(result)
    lines = [
        "## Lanes: the batched ResNet at L = 8, 16, 32, 64, and this host",
        "",
        f"Host: {cpu_info()[0]}, widest f64 vector {result.width_bits} bit ({result.isa}); "
        f"one-thread DGEMM {result.dgemm_gflops:.1f} GFLOP/s. The paper ResNet (P = 2,000, "
        f"{result.flops_per_step:,} flop per step), ms per 10 s run, medians of "
        f"{len(next(iter(result.samples.values()), []))} fresh processes per tree "
        f"(load average {result.load_before} before, {result.load_after} after).",
        "",
        md_table(["batched ResNet", "ms/run", "baseline ms/run", "before / after",
                  "of DGEMM", "target ms/run"], rows),
    ]
    if best is not None:
        verdict = "" if target is None else \
            (" — met" if best[1] <= target else f" — not met ({best[1] / target:.2f}× it)")
        lines += ["", f"Best: L = {best[0]}, {best[1]:.2f} ms per run, "
                      f"{result.fraction_of_dgemm(best[1]) * 100:.1f} % of this host's DGEMM "
                      f"rate; target {fmt(target, 1) if target else 'n/a'} ms{verdict}. "
                      f"L = 16, 32, 64 within {spread * 100:.1f} % of each other here "
                      f"(issue 29's AVX2 host: within {LANE_SPREAD * 100:.0f} %)."]
    if result.baseline:
        lines += ["", f"Baseline: commit {result.baseline}, timed in the same rounds."]
    return "\n".join(lines) + "\n"


def _spread(result: LanesResult) -> float:
    values = [ms for lane in (16, 32, 64) if (ms := result.ms_per_run(lane)) is not None]
    return (max(values) / min(values) - 1.0) if values else float("nan")


if __name__ == "__main__" and len(sys.argv) > 2 and sys.argv[1] == "--probe":
    print(json.dumps(_probe(**json.loads(sys.argv[2]))))
