"""Issue 28's controller variants: the paper's kernels before and after, and what each costs.

    .venv/bin/python benchmarks/variants.py --baseline ../old [--repeats 5]

Each measurement runs in a fresh process (a probe: this file with ``--probe``), this
checkout's and the baseline's (a ``git worktree`` of an earlier commit, imported first on
``PYTHONPATH`` as :func:`suite.environment.package_of` does) interleaved repeat by repeat; a
probe calls its kernel once (compiling it, or loading it from Numba's cache), then times the
next call in CPU time (``time.process_time``: the kernels are single-threaded, and on a
shared machine the wall time is mostly the others' load). Printed: medians in µs per
simulated run-step of the paper's ResNet (n = 10, 10 blocks of width 10, plant seed 0) in
the batched (64 runs) and the per-run kernel (4 runs), before and after, bare and with
measurement noise and a per-run disturbance on the same plant (``noisy-batched``: issue 29
made those run-time data of the paper's kernel, which must cost under 2 %); then, after only,
the per-run kernel with each variant (the sat and tanh robust terms, the projection law, on
the same plant), and the input gain on the harvested predator–prey plant (n = 2, the same
ResNet shape), as seconds per 10 s run (10⁴ steps of dt = 1e-3).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEPS = 2000


def _probe(case: str) -> float:
    """µs per run-step of ``case`` (in this process: its kernel once, then timed)."""
    import numpy as np

    from resnet_mc.kernels import network_layout, simulate
    from resnet_mc.pipeline.randomness import draw_plant, initial_weights

    gains = dict(sigma_e=2.0, sigma_s=2.0, gamma=1.0, dt=1e-3, n_steps=STEPS)
    if case == "input-gain":
        import numba

        from resnet_mc.kernels import Scenario, sinusoid_tables

        @numba.njit
        def drift(x, params):
            return np.array([2 / 3 * x[0] - 4 / 3 * x[0] * x[1], x[0] * x[1] - x[1]])

        @numba.njit
        def gain(x, params):
            return np.array([[-x[0], 0.0], [0.0, -x[1]]])

        layout = network_layout("resnet", 2, blocks=10, hidden_layers=1, width=10)
        xd = sinusoid_tables(1.5, 0.5, np.array([0.5, 1.0]), 0.0, dt=1e-3, n_steps=STEPS)
        scenario = Scenario(drift=drift, params=np.zeros(1), reference=xd, input_gain=gain)
        theta0 = initial_weights(range(4), layout.n_weights, 0.05)
        args = (layout, None, np.array([1.0, 0.5]), None, theta0)
        kw = dict(gains, scenario=scenario)
    else:
        layout = network_layout("resnet", 10, blocks=10, hidden_layers=1, width=10)
        plant = draw_plant(0, 10)
        batched = case in ("paper-batched", "noisy-batched")
        runs = 64 if batched else 4
        theta0 = initial_weights(range(runs), layout.n_weights, 0.05)
        args = (layout, plant.A, plant.x0, plant.omega, theta0)
        kw = dict(gains, method="batched" if batched else "per-run")
        if case == "noisy-batched":
            from resnet_mc.kernels import Scenario

            rng = np.random.default_rng(0)
            kw["scenario"] = Scenario(
                disturbance=rng.normal(size=(runs, STEPS, 10)) * 0.1,
                measurement_noise=rng.normal(size=(runs, STEPS, 10)) * 0.01)
        kw |= {"sat": dict(robust="sat", robust_width=0.05),
               "tanh": dict(robust="tanh", robust_width=0.05),
               "projection": dict(adaptation="projection", theta_bar=0.6)}.get(case, {})
    simulate(*args, **kw)
    start = time.process_time()  # CPU time: on a shared machine, waiting is not the kernel's
    simulate(*args, **kw)
    return (time.process_time() - start) / (theta0.shape[0] * STEPS) * 1e6


def _run(case: str, package: Path | None) -> float:
    env = dict(os.environ)
    if package is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(package), env.get("PYTHONPATH", ""))
                                            if p)
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--probe", case],
                          env=env, capture_output=True, text=True, check=False,
                          cwd=tempfile.gettempdir())
    if done.returncode != 0:
        raise RuntimeError(f"probe {case} failed:\n{done.stderr}")
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", type=Path, help="a checkout of an earlier commit")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--probe", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.probe:
        print(_probe(args.probe))
        return
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from suite.environment import package_of

    samples: dict[tuple[str, str], list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="variants-baseline-") as tmp:
        package = package_of(args.baseline, Path(tmp)) if args.baseline else None
        for rep in range(args.repeats):
            print(f"repeat {rep + 1}/{args.repeats}", file=sys.stderr)
            for case in ("paper-batched", "paper-per-run", "noisy-batched"):
                for label, pkg in (("before", package), ("after", None)):
                    if label == "before" and pkg is None:
                        continue
                    samples.setdefault((case, label), []).append(_run(case, pkg))
            for case in ("sat", "tanh", "projection", "input-gain"):
                samples.setdefault((case, "after"), []).append(_run(case, None))
    medians = {key: statistics.median(v) for key, v in samples.items()}
    print(json.dumps({f"{c} {lab}": v for (c, lab), v in medians.items()}, indent=1))
    print("| kernel | before µs/step | after µs/step | after / before |\n|---|---|---|---|")
    for case in ("paper-batched", "paper-per-run", "noisy-batched"):
        before, after = medians.get((case, "before")), medians[(case, "after")]
        ratio = f"{after / before:.3f}" if before else "n/a"
        print(f"| {case} | {before or float('nan'):.3f} | {after:.3f} | {ratio} |")
    print("\n| variant (per-run kernel) | µs/step | s per 10 s run | / paper per-run |\n"
          "|---|---|---|---|")
    base = medians[("paper-per-run", "after")]
    for case in ("sat", "tanh", "projection", "input-gain"):
        v = medians[(case, "after")]
        print(f"| {case} | {v:.3f} | {v * 1e4 / 1e6:.3f} | {v / base:.3f} |")


if __name__ == "__main__":
    main()
