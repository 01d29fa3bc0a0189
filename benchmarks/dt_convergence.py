"""The Euler step convergence check behind the studies' default dt.

For each plant draw and architecture, simulate the paper's settings (T = 10 s, σ_e = σ_s = 2,
Γ = I, weights ~ U(-0.05, 0.05)) at a step dt and at dt/10, and print the largest relative
difference of each metric over the seeds. The criterion (issue 3): Table I's metrics —
J, ‖e_rms‖, ‖f̃_rms‖, ‖u_rms‖ — within 1 % of the 10× finer step.

    .venv/bin/python benchmarks/dt_convergence.py --plants 0 1 2 --seeds 6 --dt 1e-3 5e-4

e_tail_max and e_final are printed too: with the sliding-mode term σ_s sgn(e) the error
chatters with an amplitude proportional to dt, so those two do not converge to a dt-free
value; they are reported, never used to pick a run.
"""

from __future__ import annotations

import argparse

import numpy as np

from resnet_mc.kernels import network_layout, simulate
from resnet_mc.pipeline.randomness import draw_plant, initial_weights

METRICS = ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_tail_max", "e_final")
TABLE_I = ("cost", "e_rms", "f_tilde_rms", "u_rms")
ARCHITECTURES = {
    "resnet": dict(kind="resnet", blocks=10, hidden_layers=1, width=10),
    "shallow-100": dict(kind="shallow", width=100),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--dt", type=float, nargs="+", default=[1e-3, 5e-4])
    parser.add_argument("--t-final", type=float, default=10.0)
    args = parser.parse_args()
    print("| plant | architecture | dt | runs | " + " | ".join(METRICS) + " | Table I ≤ 1 % |")
    print("|---" * (len(METRICS) + 5) + "|")
    for plant_seed in args.plants:
        plant = draw_plant(plant_seed, 10)
        for name, spec in ARCHITECTURES.items():
            spec = dict(spec)
            layout = network_layout(spec.pop("kind"), 10, **spec)
            theta0 = initial_weights(range(args.seeds), layout.n_weights, 0.05)
            for dt in args.dt:
                runs = {}
                for step in (dt, dt / 10):
                    runs[step] = simulate(layout, plant.A, plant.x0, plant.omega, theta0,
                                          dt=step, n_steps=int(round(args.t_final / step)),
                                          sigma_e=2.0, sigma_s=2.0, gamma=1.0)
                coarse, fine = runs[dt], runs[dt / 10]
                ok = ~coarse.diverged & ~fine.diverged
                rel = {m: float(np.max(np.abs(getattr(coarse, m)[ok] / getattr(fine, m)[ok] - 1)))
                       if ok.any() else float("nan") for m in METRICS}
                passed = all(rel[m] <= 0.01 for m in TABLE_I)
                cells = " | ".join(f"{100 * rel[m]:.2f} %" for m in METRICS)
                print(f"| {plant_seed} | {name} | {dt:g} | {int(ok.sum())} | {cells} | "
                      f"{'yes' if passed else 'no'} |", flush=True)


if __name__ == "__main__":
    main()
