"""The forced Duffing example (studies/duffing.toml) against a plain-numpy Euler loop.

The study draws δ, α and β per plant seed; its runs of the robust controller alone (``none``,
Φ ≡ 0) for every one of its 20 plant draws, run through the real ``mc`` and read back from
the Parquet, are re-computed here from the study's equations alone: the draws from the
documented convention, ẋ1 = x2, ẋ2 = −δ x2 − α x1 − β x1³ + γ cos ωt, the reference
x_d = (sin t, cos t), u = ẋ_d − σ_e e − σ_s sgn(e), and the metrics of docs/numerics.md.
Every stored metric agrees to a relative 1e-12, and every drawn column exactly.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from .conftest import rows, run_mc

STUDY = Path(__file__).resolve().parents[2] / "studies" / "duffing.toml"
METRICS = ("cost", "e_rms", "f_tilde_rms", "u_rms", "e_final", "e_tail_max")


def _draws(plant_seed: int, params: dict) -> dict[str, float]:
    """δ, α, β of ``plant_seed``: the convention written out again (uniform, file order)."""
    rng = np.random.default_rng(np.random.SeedSequence(plant_seed, spawn_key=(0,)))
    return {name: rng.uniform(*params[name]["uniform"]) for name in ("delta", "alpha", "beta")}


def _euler(delta: float, alpha: float, beta: float, *, gamma: float, omega: float,
           x0: list[float], phase: list[float], dt: float, n_steps: int, sigma_e: float,
           sigma_s: float, q: float = 1.0, r: float = 0.01) -> dict[str, float]:
    """One run of the robust controller alone on the forced Duffing oscillator, plain numpy."""
    x = np.array(x0, dtype=float)
    phase_ = np.array(phase, dtype=float)
    cost = e2 = f2 = u2 = tail = 0.0
    for i in range(n_steps):
        t = i * dt
        x_d, xd_dot = np.sin(1.0 * t + phase_), np.cos(1.0 * t + phase_)
        e = x - x_d
        u = xd_dot - sigma_e * e - sigma_s * np.sign(e)
        f = np.array([x[1], -delta * x[1] - (alpha * x[0] + beta * (x[0] * x[0] * x[0]))
                      + gamma * math.cos(omega * t)])
        ee = float(e @ e)
        cost += (q * ee + r * float(u @ u)) * dt
        e2, f2, u2 = e2 + ee, f2 + float(f @ f), u2 + float(u @ u)
        if 2 * i >= n_steps:
            tail = max(tail, math.sqrt(ee))
        x = x + dt * (f + u)
    end = n_steps * dt
    return {"cost": cost, "e_rms": math.sqrt(e2 / n_steps), "f_tilde_rms": math.sqrt(f2 / n_steps),
            "u_rms": math.sqrt(u2 / n_steps),
            "e_final": float(np.linalg.norm(x - np.sin(end + phase_))), "e_tail_max": tail}


def test_the_duffing_runs_are_the_plain_numpy_euler_loop(tmp_path):
    settings = tomllib.loads(STUDY.read_text())
    plant, simulation = settings["plant"], settings["simulation"]
    params, controller = plant["params"], settings["controller"]
    results = tmp_path / "results"
    done = run_mc("run", STUDY, "--results", results, "--arch", "none", "--seeds", "0:1",
                  "--quiet", timeout=600)
    assert done.returncode == 0, done.stderr
    frame = rows(results, "duffing")
    assert sorted(frame["plant_seed"]) == list(range(20)) and (frame["status"] == "ok").all()
    n_steps = round(simulation["t_final"] / simulation["dt"])
    for _, row in frame.iterrows():
        drawn = _draws(int(row["plant_seed"]), params)
        assert [row[f"param_{k}"] for k in drawn] == list(drawn.values())  # exact
        expected = _euler(**drawn, gamma=params["gamma"], omega=params["omega"],
                          x0=plant["x0"], phase=settings["reference"]["phase"],
                          dt=simulation["dt"], n_steps=n_steps,
                          sigma_e=controller["sigma_e"], sigma_s=controller["sigma_s"])
        for name in METRICS:
            assert math.isclose(row[name], expected[name], rel_tol=1e-12, abs_tol=0.0), (
                row["plant_seed"], name, row[name], expected[name])
    assert frame["cost"].nunique() == 20  # every draw its own plant
