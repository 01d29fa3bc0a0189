"""Parameter uncertainty: a Python plant's params and x0 drawn per plant seed.

The draws are checked against the convention written out again here (``_convention``), to
the last bit; they come from the plant stream alone (the weights and the noise of a run are
the same whatever the plant seed, and the draws the same whatever the Monte Carlo seeds, the
weights or the noise). A real small study runs through ``mc run`` and its Parquet is read
back: each drawn value a float64 column, exact, beside a swept fixed parameter. Every load
error goes through the CLI: exit 2, one line, nothing written. The plant is the two-state
plant of ``test_user_modules`` and the network ``none``, so no new kernel specialisation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from resnet_mc.pipeline.cli import app
from resnet_mc.pipeline.randomness import initial_weights
from resnet_mc.pipeline.study import load_study
from resnet_mc.pipeline.study.inputs import kernel_inputs

from .conftest import rows, run_mc

STUDY = """\
name = "uncertain"

[plant]
kind = "python"
module = "plants/p.py"
x0 = { uniform = [[0.0, -1.0], [1.0, 1.0]] }
seed = [0, 3]

[plant.params]
a = { uniform = [0.5, 1.5] }
k = 0.3
b = { normal = [2.0, 0.1] }
c = { lognormal = [-1.0, 0.2] }

[reference]
omega = [1.0, 2.0]

[simulation]
t_final = 0.01
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 2
weight_init = 0.05

[[architecture]]
name = "none"
kind = "none"
"""

#: Reads params a, k, b and c.
PLANT = """\
import numpy as np


def drift(x, params):
    return np.array([-params.a * x[0] + params.k * x[1], -params.b * x[1] - params.c * x[0]])
"""

#: The distribution entries of STUDY's params in file order, and its x0 bounds.
DRAWS = [("uniform", 0.5, 1.5), ("normal", 2.0, 0.1), ("lognormal", -1.0, 0.2)]
X0_LO, X0_HI = [0.0, -1.0], [1.0, 1.0]
DRAWN = ["param_a", "param_b", "param_c", "x0_0", "x0_1"]


def _convention(plant_seed: int, draws=DRAWS, lo=X0_LO, hi=X0_HI) -> dict[str, float]:
    """The documented convention, written out again (docs/numerics.md)."""
    rng = np.random.default_rng(np.random.SeedSequence(plant_seed, spawn_key=(0,)))
    out = {}
    for name, (kind, a, b) in zip("abc", draws, strict=True):
        out[f"param_{name}"] = {"uniform": rng.uniform, "normal": rng.normal,
                                "lognormal": rng.lognormal}[kind](a, b)
    x0 = rng.uniform(np.array(lo), np.array(hi))
    out.update({f"x0_{i}": float(v) for i, v in enumerate(x0)})
    return out


def _study(folder: Path, text: str = STUDY, module: str = PLANT, name: str = "s.toml") -> Path:
    (folder / "plants").mkdir(exist_ok=True)
    (folder / "plants" / "p.py").write_text(module)
    path = folder / name
    path.write_text(text)
    return path


def _edit(*replacements: tuple[str, str], text: str = STUDY) -> str:
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


# -- the draws ---------------------------------------------------------------------------

def test_the_draws_are_the_documented_convention(tmp_path):
    study = load_study(_study(tmp_path))
    assert study.plant.plant_seeds() == [0, 1, 2]
    for plant_seed in (0, 1, 2):
        plant = study.plant.plant(plant_seed)
        expected = _convention(plant_seed)
        params = dict(plant.params)
        assert list(params) == ["a", "k", "b", "c"]  # the file's order, fixed k in place
        assert params["k"] == 0.3
        for name in "abc":
            assert params[name] == expected[f"param_{name}"], name  # exact
        assert plant.x0.dtype == np.float64
        assert plant.x0.tolist() == [expected["x0_0"], expected["x0_1"]]
        again = load_study(tmp_path / "s.toml").plant.plant(plant_seed)  # reproducible
        assert dict(again.params) == params and np.array_equal(again.x0, plant.x0)
    assert dict(study.plant.plant(0).params) != dict(study.plant.plant(1).params)


def test_the_draws_are_independent_of_the_weight_and_noise_streams(tmp_path):
    """Changing the plant seed changes no run's noise (or weights); changing the Monte Carlo
    seeds, the weights and the noise changes no draw. Neither shares a stream with the
    other: plant seed s's draws are not those of run seed s's weight or noise stream."""
    noisy = _edit(("[simulation]", '[disturbance]\nkind = "white"\nintensity = 0.1\n'
                                   "measurement_noise = 0.01\n\n[simulation]"))
    study = load_study(_study(tmp_path, noisy))
    seeds = [0, 1, 2]
    inputs = [kernel_inputs(study.plant.plant(p), study.scenario, study.simulation, seeds)
              for p in (0, 1, 2)]
    assert not np.array_equal(inputs[0].x0, inputs[1].x0)  # the plants differ ...
    for other in inputs[1:]:  # ... the noise of every run does not
        assert np.array_equal(other.scenario.disturbance, inputs[0].scenario.disturbance)
        assert np.array_equal(other.scenario.measurement_noise,
                              inputs[0].scenario.measurement_noise)
    other_plants = load_study(_study(tmp_path, _edit(("seed = [0, 3]", "seed = [5, 8]"),
                                                     text=noisy), name="o.toml"))
    moved = kernel_inputs(other_plants.plant.plant(5), other_plants.scenario,
                          other_plants.simulation, seeds)
    assert np.array_equal(moved.scenario.disturbance, inputs[0].scenario.disturbance)
    # the other way round: other Monte Carlo seeds, weights and noise, the same draws
    changed = _edit(("seeds = 2", "seeds = [10, 14]"), ("weight_init = 0.05", "weight_init = 0.5"),
                    ("intensity = 0.1", "intensity = 0.3"), text=noisy)
    other_runs = load_study(_study(tmp_path, changed, name="r.toml"))
    for p in (0, 1, 2):
        mine, theirs = study.plant.plant(p), other_runs.plant.plant(p)
        assert dict(mine.params) == dict(theirs.params) and np.array_equal(mine.x0, theirs.x0)
    # and no stream is shared: seed s's weight and noise streams draw other numbers
    for s in (0, 1, 2):
        drawn = _convention(s)
        weights = initial_weights([s], 5, 1.0)[0]
        assert not np.isin(list(drawn.values()), weights).any()
        for key in (1, 2):
            rng = np.random.default_rng(np.random.SeedSequence(s, spawn_key=(key,)))
            assert rng.uniform(0.5, 1.5) != drawn["param_a"]


# -- through the CLI -------------------------------------------------------------------------

def test_drawn_values_are_float64_columns_of_the_rows(tmp_path):
    """Three plant draws × two seeds: the drawn values in the rows, exact, read back by the
    pipeline and by pandas; mc trace re-simulates a drawn plant's run; a resume runs none."""
    path = _study(tmp_path)
    results = tmp_path / "results"
    done = run_mc("run", path, "--results", results, "--jobs", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    frame = rows(results, "uncertain")
    assert len(frame) == 3 * 2 and (frame["status"] == "ok").all()
    assert sorted(frame["plant_seed"].unique()) == [0, 1, 2]
    assert (frame[DRAWN].dtypes == "float64").all()
    assert not {"param_k", "params.k"} & set(frame.columns)  # a fixed value has no column
    for plant_seed, group in frame.groupby("plant_seed"):
        expected = _convention(int(plant_seed))
        for column in DRAWN:
            assert (group[column] == expected[column]).all(), (plant_seed, column)
    # the same rows read by another reader, straight from the Parquet files
    by_reader = pd.read_parquet(results / "uncertain" / "runs")
    assert set(DRAWN) <= set(by_reader.columns) and len(by_reader) == len(frame)
    for _, row in by_reader.iterrows():
        expected = _convention(int(row["plant_seed"]))
        assert [row[c] for c in DRAWN] == [expected[c] for c in DRAWN]
    assert frame.groupby("plant_seed")["cost"].nunique().eq(1).all()  # none: no weights
    assert frame["cost"].nunique() == 3  # each plant its own run
    # a run of plant seed 2 re-simulated by mc trace is the stored run
    traced = run_mc("trace", path, "--arch", "none", "--seed", "1", "--plant-seed", "2",
                    "--results", results, "--output", tmp_path / "t.parquet")
    assert traced.returncode == 0 and "equals the stored run" in traced.stdout, traced.stderr
    # and resuming runs nothing: the drawn plants are the stored ones
    again = run_mc("run", path, "--results", results, "--jobs", "1", "--quiet")
    assert again.returncode == 0 and "6 of 6 were already stored" in again.stdout, again.stdout
    # other bounds are another study: the results folder's guard refuses it, rows untouched
    path.write_text(_edit(("uniform = [0.5, 1.5]", "uniform = [0.5, 1.6]")))
    refused = run_mc("run", path, "--results", results, "--quiet")
    assert refused.returncode == 2 and "plant.params.a" in refused.stderr, refused.stderr
    pd.testing.assert_frame_equal(rows(results, "uncertain"), frame, check_exact=True)


def test_a_fixed_parameter_is_swept_over_the_same_draws(tmp_path):
    """[sweep.params] k beside drawn a, b, c: every plant draw at both grid points, the same
    draws at each, k a column of its own."""
    path = _study(tmp_path, _edit(("k = 0.3\n", ""),
                                  ("[monte_carlo]", "[sweep.params]\nk = [0.3, 0.6]\n\n"
                                                    "[monte_carlo]")))
    results = tmp_path / "results"
    done = run_mc("run", path, "--results", results, "--jobs", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    frame = rows(results, "uncertain")
    assert len(frame) == 2 * 3 * 2 and (frame["status"] == "ok").all()
    assert sorted(frame.groupby(["params.k", "plant_seed"]).size().items()) == [
        ((k, p), 2) for k in (0.3, 0.6) for p in (0, 1, 2)]
    for (_, plant_seed), group in frame.groupby(["params.k", "plant_seed"]):
        expected = _convention(int(plant_seed))
        assert all((group[c] == expected[c]).all() for c in DRAWN), plant_seed
    assert frame.groupby("plant_seed")["cost"].nunique().eq(2).all()  # k changes the run


def test_a_plant_without_distributions_keeps_its_rows_and_hash(tmp_path):
    """No drawn value, no column, no plant seed: the canonical form (and so the hash and
    the rows' schema) of every Python plant written before distributions."""
    fixed = _edit(("{ uniform = [0.5, 1.5] }", "1.0"), ("{ normal = [2.0, 0.1] }", "2.0"),
                  ("{ lognormal = [-1.0, 0.2] }", "0.5"),
                  ("{ uniform = [[0.0, -1.0], [1.0, 1.0]] }", "[1.0, 0.5]"),
                  ("seed = [0, 3]\n", ""))
    study = load_study(_study(tmp_path, fixed))
    assert study.extra_columns == () and study.plant.plant_seeds() == [None]
    assert set(study.canonical()["plant"]) == {"n", "kind", "module", "function", "sha256",
                                               "params", "x0"}
    assert study.canonical()["plant"]["params"] == {"a": 1.0, "k": 0.3, "b": 2.0, "c": 0.5}
    drawn = load_study(_study(tmp_path, name="d.toml"))
    assert drawn.extra_columns == tuple(DRAWN)


@pytest.mark.parametrize(("old", "new"), [
    ("uniform = [0.5, 1.5]", "uniform = [0.5, 1.6]"),
    ("uniform = [0.5, 1.5]", "uniform = [0.4, 1.5]"),
    ("uniform = [0.5, 1.5]", "normal = [0.5, 1.5]"),
    ("normal = [2.0, 0.1]", "normal = [2.0, 0.2]"),
    ("lognormal = [-1.0, 0.2]", "lognormal = [-1.1, 0.2]"),
    ("[[0.0, -1.0], [1.0, 1.0]]", "[[0.0, -1.0], [1.0, 2.0]]"),
    ("{ uniform = [[0.0, -1.0], [1.0, 1.0]] }", "[0.5, 0.0]"),
    ("{ uniform = [0.5, 1.5] }", "1.0"),
    ("seed = [0, 3]", "seed = [0, 4]"),
])
def test_the_hash_changes_with_a_distribution(tmp_path, old, new):
    base = load_study(_study(tmp_path))
    changed = load_study(_study(tmp_path, _edit((old, new)), name="c.toml"))
    assert changed.hash != base.hash


# -- load errors ---------------------------------------------------------------------------

A = "{ uniform = [0.5, 1.5] }"
X0 = "{ uniform = [[0.0, -1.0], [1.0, 1.0]] }"
#: case -> (the study's edits, the message after "<file>: ").
REFUSED = {
    "lo >= hi": ((A, "{ uniform = [1.5, 0.5] }"),
                 "plant.params.a.uniform: lo must be < hi; got [1.5, 0.5]"),
    "lo == hi": ((A, "{ uniform = [1.0, 1.0] }"),
                 "plant.params.a.uniform: lo must be < hi; got [1.0, 1.0]"),
    "sd < 0": (("normal = [2.0, 0.1]", "normal = [2.0, -0.1]"),
               "plant.params.b.normal: sd must be >= 0; got [2.0, -0.1]"),
    "sigma < 0": (("lognormal = [-1.0, 0.2]", "lognormal = [-1.0, -0.2]"),
                  "plant.params.c.lognormal: sigma must be >= 0; got [-1.0, -0.2]"),
    "unknown distribution": (
        (A, "{ triangular = [0.5, 1.5] }"),
        "plant.params.a: unknown distribution 'triangular'; allowed: { uniform = [lo, hi] }, "
        "{ normal = [mean, sd] } or { lognormal = [mu, sigma] }"),
    "two distributions": (
        (A, "{ uniform = [0.5, 1.5], normal = [1.0, 0.1] }"),
        "plant.params.a: must be a number or one distribution, { uniform = [lo, hi] }, "
        "{ normal = [mean, sd] } or { lognormal = [mu, sigma] }; got a table with 2 keys "
        "(uniform, normal)"),
    "one number": ((A, "{ uniform = [0.5] }"),
                   "plant.params.a.uniform: must be [lo, hi], two numbers, e.g. "
                   "{ uniform = [0.1, 0.3] }; got [0.5]"),
    "not a list": ((A, "{ uniform = 0.5 }"),
                   "plant.params.a.uniform: must be [lo, hi], two numbers, e.g. "
                   "{ uniform = [0.1, 0.3] }; got a number (0.5)"),
    "not a number": ((A, '{ uniform = [0.5, "1.5"] }'),
                     'plant.params.a.uniform.hi: must be a number; got a string ("1.5")'),
    "infinite bound": ((A, "{ uniform = [0.5, inf] }"),
                       "plant.params.a.uniform.hi: must be a finite number; got inf"),
    "too wide": ((A, "{ uniform = [-1e308, 1e308] }"),
                 "plant.params.a.uniform: hi - lo must be a finite number (numpy draws "
                 "lo + (hi - lo) u); got [-1e+308, 1e+308]"),
    "x0 of two lengths": (
        (X0, "{ uniform = [[0.0, -1.0], [1.0]] }"),
        "plant.x0.uniform: must be [[lo_1, ..., lo_n], [hi_1, ..., hi_n]], two lists of n "
        "numbers each, e.g. x0 = { uniform = [[-1.0, -1.0], [1.0, 1.0]] }; got "
        "[[0.0, -1.0], [1.0]]"),
    "x0 lo >= hi": ((X0, "{ uniform = [[0.0, 1.0], [1.0, 1.0]] }"),
                    "plant.x0.uniform: lo must be < hi, hi - lo finite, in every state; state "
                    "1 has lo = 1.0, hi = 1.0"),
    "x0 not uniform": ((X0, "{ normal = [[0.0, -1.0], [1.0, 1.0]] }"),
                       "plant.x0: must be a list of numbers or { uniform = [[lo_1, ..., lo_n], "
                       "[hi_1, ..., hi_n]] }; got a table with keys normal"),
    "no plant seeds": (("seed = [0, 3]\n", ""),
                       "plant.seed: missing; required: plant.params.a is a distribution, drawn "
                       "once per plant seed: give the plant seeds, e.g. seed = [0, 20] (20 "
                       "plants) or seed = 0 (one)"),
    "a drawn value not finite": (
        ("lognormal = [-1.0, 0.2]", "lognormal = [800.0, 0.2]"),
        f"plant.params.c: plant seed 0 draws param_a = {_convention(0)['param_a']!r}, "
        f"param_b = {_convention(0)['param_b']!r}, param_c = inf, "
        f"x0_0 = {_convention(0)['x0_0']!r}, x0_1 = {_convention(0)['x0_1']!r}: a drawn "
        "value must be finite; narrow the distribution"),
    "x0 of another n than the drift's": (
        (X0, "{ uniform = [[0.0, -1.0, 0.0], [1.0, 1.0, 1.0]] }"),
        "plant.function: drift(x0, params) of plants/p.py must return an array of shape "
        "(3,), the shape of x0; got shape (2,) (plant seed 0, which draws param_a = "),
    "drawn and swept": (
        ("[monte_carlo]", "[sweep.params]\na = [1.0, 2.0]\n\n[monte_carlo]"),
        'sweep.params.a: is also set as plant.params.a = {"uniform": [0.5, 1.5]}; a setting '
        "is either set or swept: remove one of the two"),
}
FIXED = _edit((A, "1.0"), ("{ normal = [2.0, 0.1] }", "2.0"), ("{ lognormal = [-1.0, 0.2] }",
                                                                 "0.5"), (X0, "[1.0, 0.5]"))
#: A plant that draws nothing, given plant seeds.
REFUSED_FIXED = {
    "plant seeds without a distribution": (
        (), "plant.seed: this python plant draws nothing (no params entry or x0 is a "
            "distribution), so a plant seed would change no run: remove plant.seed, or make a "
            "parameter a distribution, e.g. params.k = { uniform = [0.5, 1.5] }"),
    "swept plant seeds without a distribution": (
        (("seed = [0, 3]\n", ""), ("[monte_carlo]", "[sweep]\nplant_seed = [0, 1]\n\n"
                                                    "[monte_carlo]")),
        "plant.module: sweep.plant_seed draws plants, and this python plant draws nothing "
        "(no params entry or x0 is a distribution): remove sweep.plant_seed, or make a "
        "parameter a distribution, e.g. params.k = { uniform = [0.5, 1.5] }"),
}


def _refused_in_process(folder: Path, path: Path) -> str:
    before = sorted(p.relative_to(folder) for p in folder.rglob("*"))
    result = CliRunner().invoke(app, ["run", str(path), "--results", str(folder / "results"),
                                      "--quiet"], env={"COLUMNS": "400"}, prog_name="mc")
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert sorted(p.relative_to(folder) for p in folder.rglob("*")) == before  # nothing
    return lines[0].removeprefix("error: ")


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_bad_distribution_is_refused_at_load(tmp_path, case):
    edit, message = REFUSED[case]
    path = _study(tmp_path, _edit(edit))
    assert _refused_in_process(tmp_path, path).startswith(f"{path}: {message}")


@pytest.mark.parametrize("case", list(REFUSED_FIXED))
def test_plant_seeds_of_a_plant_that_draws_nothing_are_refused(tmp_path, case):
    edits, message = REFUSED_FIXED[case]
    path = _study(tmp_path, _edit(*edits, text=FIXED))
    assert _refused_in_process(tmp_path, path) == f"{path}: {message}"


def test_a_drift_that_raises_at_one_draw_is_refused_naming_it(tmp_path):
    """The drift is called at every plant seed's draw: of plant seeds 0, 1, 2 only 0 draws
    x0_0 < 0.2 (0.126, 0.320, 0.601), where this drift raises."""
    assert [_convention(p)["x0_0"] < 0.2 for p in (0, 1, 2)] == [True, False, False]
    module = PLANT.replace("    return", "    if x[0] < 0.2:\n        raise ValueError("
                                         "'x0 too small')\n    return")
    path = _study(tmp_path, module=module)
    drawn = ", ".join(f"{k} = {v!r}" for k, v in _convention(0).items())
    assert _refused_in_process(tmp_path, path) == (
        f"{path}: plant.function: drift(x0, params) of plants/p.py raised ValueError: x0 too "
        f"small (plant seed 0, which draws {drawn})")
    fine = _study(tmp_path, _edit(("seed = [0, 3]", "seed = [1, 3]")), module=module,
                  name="f.toml")
    assert load_study(fine).plant.plant_seeds() == [1, 2]  # seeds 1 and 2 alone load


def test_a_bad_distribution_is_refused_by_a_real_mc_process(tmp_path):
    path = _study(tmp_path, _edit(("normal = [2.0, 0.1]", "normal = [2.0, -0.1]")))
    done = run_mc("run", path, "--results", tmp_path / "results", "--quiet")
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (f"error: {path}: plant.params.b.normal: sd must be >= 0; "
                                   "got [2.0, -0.1]")
    assert not (tmp_path / "results").exists()
