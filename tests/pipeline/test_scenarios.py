"""Scenarios in study files: plant kinds, references, disturbances, noise and activations.

What a study file says about its world: the example studies, the canonical form and hash (a
setting at its default leaves a study's hash as it was; a module's text is part of it),
sweeps of scenario settings, every refusal (through the real CLI: exit 2, one line naming
the key, nothing written), the kernels' inputs of a batch (the paper's scenario gives none),
and runs with noise reproducible from their seeds, independent of the weight streams.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from resnet_mc import kernels
from resnet_mc.pipeline import storage, trace
from resnet_mc.pipeline.cli import app
from resnet_mc.pipeline.randomness import initial_weights, noise_draws, stream
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import StudyError, describe_changes, load_study
from resnet_mc.pipeline.study.inputs import kernel_inputs

from .conftest import TINY_STUDY

STUDIES = Path(__file__).resolve().parents[2] / "studies"

LORENZ = '''\
import numpy as np


def drift(x, params):
    return np.array([params.sigma * (x[1] - x[0]), x[0] * (params.rho - x[2]) - x[1],
                     x[0] * x[1] - params.beta * x[2]])
'''

#: TINY_STUDY on the Lorenz plant of module lorenz.py beside it, with its own reference.
PYTHON_PLANT = TINY_STUDY.replace("seed = 3\nn = 3", '''kind = "python"
module = "lorenz.py"
params = { sigma = 10.0, rho = 28.0, beta = 2.6666666666666665 }
x0 = [0.0, 1.0, 0.0]

[reference]
offset = [0.0, 0.0, 25.0]
amplitude = 5.0
omega = [1.0, 1.0, 2.0]''').replace("sigma_e = 2.0", "sigma_e = 10.0")


def _write(folder: Path, text: str, name: str = "s.toml", module: str | None = LORENZ) -> Path:
    if module is not None:
        (folder / "lorenz.py").write_text(module)
    path = folder / name
    path.write_text(text)
    return path


def _edit(text: str, *pairs: tuple[str, str]) -> str:
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


# ---------------------------------------------------------------------------------------
# the examples, the canonical form and the hash
# ---------------------------------------------------------------------------------------
def test_example_studies_load():
    lorenz = load_study(STUDIES / "lorenz.toml")
    assert (lorenz.plant.kind, lorenz.plant.n, lorenz.plant.plant_seeds()) == ("python", 3, [None])
    assert dict(lorenz.plant.params) == {"sigma": 10.0, "rho": 28.0, "beta": 8.0 / 3.0}
    assert (lorenz.disturbance.kind, lorenz.disturbance.measurement_noise) == ("white", 0.01)
    assert lorenz.architecture("resnet-sigmoid").activation == "sigmoid"
    vdp = load_study(STUDIES / "van-der-pol.toml")
    assert (vdp.plant.n, vdp.reference.omega, vdp.disturbance.kind) == (2, (1.0, 1.0), "sinusoid")
    assert vdp.architecture("resnet-swish").controller.gamma == 0.1
    for study in (lorenz, vdp):
        assert study.n_runs <= 10_000


def test_the_paper_written_out_keeps_its_hash(tmp_path):
    """Every scenario setting at its default, spelled out: the same study, the same hash."""
    explicit = _edit(TINY_STUDY, ("seed = 3\nn = 3", 'kind = "random-basis"\nseed = 3\nn = 3\n'
                                  "bound = 0.1"),
                     ('kind = "shallow"\nwidth = 4', 'kind = "shallow"\nwidth = 4\n'
                                                      'activation = "tanh"'))
    explicit += ('\n[reference]\nkind = "sinusoid"\noffset = 0.5\namplitude = 1.0\nphase = 0.0\n'
                 'omega_max = 20.0\n\n[disturbance]\nkind = "none"\nmeasurement_noise = 0.0\n')
    paper = load_study(_write(tmp_path, TINY_STUDY, "a.toml"))
    same = load_study(_write(tmp_path, explicit, "b.toml"))
    assert same.canonical() == paper.canonical() and same.hash == paper.hash
    assert same.scenario == paper.scenario


@pytest.mark.parametrize(("old", "new", "change"), [
    ("n = 3", "n = 3\nbound = 0.2", "plant.bound: (unset) -> 0.2"),
    ("[simulation]", "[reference]\nomega_max = 5.0\n\n[simulation]",
     "reference.omega_max: (unset) -> 5.0"),
    ("[simulation]", '[disturbance]\nkind = "white"\nintensity = 0.1\n\n[simulation]',
     "disturbance.intensity: (unset) -> 0.1"),
    ('kind = "shallow"\nwidth = 4', 'kind = "shallow"\nwidth = 4\nactivation = "softplus"',
     'architecture shallow-4.activation: (unset) -> "softplus"'),
])
def test_each_scenario_setting_changes_the_hash(tmp_path, old, new, change):
    paper = load_study(_write(tmp_path, TINY_STUDY, "a.toml"))
    other = load_study(_write(tmp_path, _edit(TINY_STUDY, (old, new)), "b.toml"))
    assert other.hash != paper.hash
    assert any(line.startswith(change) for line in
               describe_changes(paper.canonical(), other.canonical())), \
        describe_changes(paper.canonical(), other.canonical())


def test_a_changed_module_is_another_study_and_the_guard_refuses_it(tmp_path):
    first = load_study(_write(tmp_path, PYTHON_PLANT))
    results = ResultsDir.of(tmp_path / "results", first.name)
    storage.write_manifest(results, first)
    storage.check_study(results, first)  # the same module: accepted
    (tmp_path / "lorenz.py").write_text(LORENZ.replace("params.beta * x[2]",
                                                       "params.beta * x[2] * 1.0"))
    changed = load_study(tmp_path / "s.toml")
    assert changed.hash != first.hash
    assert changed.canonical()["plant"]["sha256"] != first.canonical()["plant"]["sha256"]
    with pytest.raises(storage.StudyChanged, match="plant.sha256"):
        storage.check_study(results, changed)


def test_a_swept_scenario_setting_is_a_grid_column(tmp_path):
    text = _edit(PYTHON_PLANT, ("[controller]", "[disturbance]\nkind = \"white\"\n\n"
                                                "[sweep]\ndisturbance_intensity = [0.0, 0.5]\n"
                                                "measurement_noise = [0.0, 0.02]\n\n"
                                                "[sweep.params]\nrho = [28.0, 35.0]\n\n"
                                                "[controller]"),
                 ("rho = 28.0, ", ""))
    study = load_study(_write(tmp_path, text))
    assert study.grid_columns == ("disturbance_intensity", "measurement_noise", "params.rho")
    assert study.sweep.n_points == 8
    last = study.grid_points()[-1].study
    assert (last.disturbance.intensity, last.disturbance.measurement_noise) == (0.5, 0.02)
    assert dict(last.plant.params)["rho"] == 35.0
    # a grid point is the same study as its settings written without a sweep
    alone = _edit(PYTHON_PLANT, ("[controller]", "[disturbance]\nkind = \"white\"\n"
                                                 "intensity = 0.5\nmeasurement_noise = 0.02\n\n"
                                                 "[controller]"),
                  ("rho = 28.0", "rho = 35.0"))
    assert load_study(_write(tmp_path, alone, "alone.toml")).hash == last.hash
    assert "rho" not in study.canonical()["plant"]["params"]
    assert study.canonical()["sweep"]["params.rho"] == [28.0, 35.0]


def test_the_plant_bound_is_swept_like_any_setting(tmp_path):
    """plant_bound's default is not in the canonical form, so a sweep over it must not remove
    it from there (it raised KeyError: 'bound'); each grid point is the study written at it."""
    swept = load_study(_write(tmp_path, _edit(TINY_STUDY, ("[simulation]", "[sweep]\n"
                                                           "plant_bound = [0.1, 0.2]\n\n"
                                                           "[simulation]"))))
    assert swept.grid_columns == ("plant_bound",) and swept.sweep.n_points == 2
    default, wider = (point.study for point in swept.grid_points())
    assert default.hash == load_study(_write(tmp_path, TINY_STUDY, "default.toml")).hash
    alone = _edit(TINY_STUDY, ("n = 3", "n = 3\nbound = 0.2"))
    assert wider.hash == load_study(_write(tmp_path, alone, "alone.toml")).hash
    assert wider.plant.plant(3).A.max() > 0.1 >= default.plant.plant(3).A.max()


# ---------------------------------------------------------------------------------------
# refusals: exit 2, one line naming the key, nothing written
# ---------------------------------------------------------------------------------------
def _python(*pairs: tuple[str, str]) -> str:
    return _edit(PYTHON_PLANT, *pairs)


BAD_MODULE = "import numpy as np\n\n\ndef drift(x, params):\n    return x.nothing\n"
#: name -> (study text, module text, the key, words the message must contain)
REFUSED = {
    "unknown plant kind": (_edit(TINY_STUDY, ("seed = 3", 'kind = "linear"\nseed = 3')), None,
                           "plant.kind", "allowed: random-basis, file, python"),
    "bound zero": (_edit(TINY_STUDY, ("n = 3", "n = 3\nbound = 0.0")), None, "plant.bound",
                   "must be > 0"),
    "module for a random plant": (_edit(TINY_STUDY, ("n = 3", 'n = 3\nx0 = [1.0]')), None,
                                  "plant.x0", "is not a setting of a random-basis plant"),
    "no such module": (_python(('module = "lorenz.py"', 'module = "missing.py"')), None,
                       "plant.module", "no such module"),
    "no such function": (_python(('module = "lorenz.py"',
                                  'module = "lorenz.py"\nfunction = "f"')), LORENZ,
                         "plant.function", "has no function 'f' (it defines drift)"),
    "syntax error": (PYTHON_PLANT, "def drift(x, params)\n    return x\n", "plant.function",
                     "lorenz.py, line 1"),
    "numba cannot compile it": (PYTHON_PLANT, BAD_MODULE, "plant.function",
                                "Numba cannot compile drift() of lorenz.py"),
    "wrong shape": (PYTHON_PLANT, "import numpy as np\n\n\ndef drift(x, params):\n"
                                  "    return x[:2]\n", "plant.function",
                    "must return an array of shape (3,), the shape of x0; got shape (2,)"),
    "not finite": (PYTHON_PLANT, "import numpy as np\n\n\ndef drift(x, params):\n"
                                 "    return x / 0.0\n", "plant.function", "must be finite"),
    "x0 not numbers": (_python(("x0 = [0.0, 1.0, 0.0]", 'x0 = [0.0, "1", 0.0]')), LORENZ,
                       "plant.x0", "must be a list of numbers"),
    "n does not fit x0": (_python(("x0 = [0.0, 1.0, 0.0]", "x0 = [0.0, 1.0, 0.0]\nn = 4")),
                          LORENZ, "plant.n", "does not fit x0"),
    "params not a name": (_python(("beta = 2.6666666666666665", '"beta-1" = 2.0')), LORENZ,
                          "plant.params.beta-1", "is not a Python name"),
    "no omega for a python plant": (_python(("omega = [1.0, 1.0, 2.0]", "")), LORENZ,
                                    "reference.omega", "a python plant draws no frequencies"),
    "omega of the wrong length": (_python(("omega = [1.0, 1.0, 2.0]", "omega = [1.0, 2.0]")),
                                  LORENZ, "reference.omega", "a list of n = 3 numbers"),
    "unknown reference kind": (_edit(TINY_STUDY, ("[simulation]", '[reference]\nkind = "ramp"'
                                                                  "\n\n[simulation]")), None,
                               "reference.kind", "allowed: sinusoid, python"),
    "negative amplitude": (_edit(TINY_STUDY, ("[simulation]", "[reference]\namplitude = -1.0"
                                                              "\n\n[simulation]")), None,
                           "reference.amplitude", "must be >= 0"),
    "unknown disturbance kind": (_edit(TINY_STUDY, ("[simulation]", '[disturbance]\nkind = '
                                                                    '"pink"\n\n[simulation]')),
                                 None, "disturbance.kind", "allowed: none, sinusoid, white"),
    "negative intensity": (_edit(TINY_STUDY, ("[simulation]", '[disturbance]\nkind = "white"\n'
                                                              "intensity = -0.1\n\n"
                                                              "[simulation]")), None,
                           "disturbance.intensity", "must be >= 0"),
    "negative measurement noise": (_edit(TINY_STUDY, ("[simulation]", "[disturbance]\n"
                                                                      "measurement_noise = "
                                                                      "-1.0\n\n[simulation]")),
                                   None, "disturbance.measurement_noise", "must be >= 0"),
    "intensity of a sinusoid": (_edit(TINY_STUDY, ("[simulation]", '[disturbance]\nkind = '
                                                                   '"sinusoid"\namplitude = 1.0'
                                                                   "\nfrequency = 1.0\n"
                                                                   "intensity = 1.0\n\n"
                                                                   "[simulation]")), None,
                                "disturbance.intensity", 'is not a setting of kind = "sinusoid"'),
    "too much noise": (_edit(TINY_STUDY, ("[simulation]", "[disturbance]\nmeasurement_noise = "
                                                          "0.1\n\n[simulation]"),
                             ("t_final = 0.3\ndt = 1e-3", "t_final = 1000.0\ndt = 1e-3")),
                       None, "disturbance.measurement_noise", "at most 1000000"),
    "unknown activation": (_edit(TINY_STUDY, ("width = 4", 'width = 4\nactivation = "relu"')),
                           None, "architecture[1] (shallow-4).activation",
                           "allowed: tanh, sigmoid, swish, softplus"),
    "activation without layers": (_edit(TINY_STUDY, ('kind = "none"', 'kind = "none"\n'
                                                                      'activation = "swish"')),
                                  None, "architecture[2] (none).activation",
                                  "has no hidden layer"),
    "a vector swept": (_edit(TINY_STUDY, ("[simulation]", "[sweep]\nreference_offset = "
                                                          "[[0.5, 0.6, 0.7], [1.0, 1.0, 1.0]]"
                                                          "\n\n[simulation]")),
                       None, "sweep.reference_offset[0]", "must be a number"),
    "params swept without a python plant": (_edit(TINY_STUDY, ("[simulation]", "[sweep.params]\n"
                                                                               "rho = [1.0]\n\n"
                                                                               "[simulation]")),
                                            None, "sweep.params.rho", "python plant"),
}


@pytest.mark.parametrize("name", list(REFUSED))
def test_a_bad_scenario_is_refused_by_mc_run(tmp_path, name):
    text, module, key, words = REFUSED[name]
    path = _write(tmp_path, text, module=module)
    before = sorted(tmp_path.rglob("*"))
    result = CliRunner().invoke(app, ["run", str(path), "--results", str(tmp_path / "results"),
                                      "--quiet"], env={"COLUMNS": "200"})
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    assert f"{path}: {key}: " in lines[0] and words in lines[0], lines[0]
    assert sorted(tmp_path.rglob("*")) == before


def test_numbas_message_names_the_file_and_line(tmp_path):
    with pytest.raises(StudyError) as refused:
        load_study(_write(tmp_path, PYTHON_PLANT, module=BAD_MODULE))
    assert refused.value.key == "plant.function"
    assert "Unknown attribute 'nothing'" in refused.value.message
    assert refused.value.message.endswith("(lorenz.py, line 5)")


# ---------------------------------------------------------------------------------------
# what the kernels get, and runs reproducible from their seeds
# ---------------------------------------------------------------------------------------
def test_the_paper_scenario_gives_the_kernels_no_scenario(tmp_path):
    study = load_study(_write(tmp_path, TINY_STUDY))
    plant = study.plant.plant(3)
    A, x0, omega, scenario = kernel_inputs(plant, study.scenario, study.simulation, [0, 1])
    assert scenario is None and A is plant.A and x0 is plant.x0 and omega is plant.omega


def test_noise_is_each_seeds_own_and_scaled(tmp_path):
    text = _edit(TINY_STUDY, ("[simulation]", '[disturbance]\nkind = "white"\nintensity = 0.3\n'
                                              "measurement_noise = 0.02\n\n[simulation]"))
    study = load_study(_write(tmp_path, text))
    sim = study.simulation
    _, _, _, scenario = kernel_inputs(study.plant.plant(3), study.scenario, sim, [4, 9])
    for row, seed in enumerate((4, 9)):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
        w, v = rng.standard_normal((sim.n_steps, 3)), rng.standard_normal((sim.n_steps, 3))
        np.testing.assert_array_equal(scenario.disturbance[row], 0.3 / math.sqrt(sim.dt) * w)
        np.testing.assert_array_equal(scenario.measurement_noise[row], 0.02 * v)
    # a run's draws do not depend on the batch it is in, nor on the weights' stream
    _, again = noise_draws([9], sim.n_steps, 3, white=True, measurement=True)
    np.testing.assert_array_equal(0.02 * again[0], scenario.measurement_noise[1])
    assert not np.array_equal(stream(9, 1).standard_normal(10), stream(9, 2).standard_normal(10))


def test_a_sinusoid_disturbance_is_one_table_for_every_run(tmp_path):
    text = _edit(TINY_STUDY, ("[simulation]", '[disturbance]\nkind = "sinusoid"\namplitude = 2.0\n'
                                              "frequency = 0.5\n\n[simulation]"))
    study = load_study(_write(tmp_path, text))
    _, _, _, scenario = kernel_inputs(study.plant.plant(3), study.scenario, study.simulation,
                                      [0, 1])
    t = np.arange(study.simulation.n_steps) * study.simulation.dt
    assert scenario.disturbance.shape == (300, 3)
    np.testing.assert_allclose(scenario.disturbance[:, 1], 2.0 * np.sin(np.pi * t), atol=1e-14)


def test_noisy_runs_are_reproducible_and_their_traces_are_the_stored_runs(tmp_path):
    """The batch's J for each seed (the batched kernel, as mc run calls it) is the trace's J
    (the per-run kernel, as mc trace and the report's checks call it), bit for bit, and a
    run's numbers do not depend on which other seeds share its batch."""
    text = _edit(PYTHON_PLANT, ("[controller]", '[disturbance]\nkind = "white"\nintensity = 0.1\n'
                                                "measurement_noise = 0.01\n\n[controller]"))
    study = load_study(_write(tmp_path, text))
    arch = study.architecture("resnet")
    layout = trace.layout_of(study, arch)
    c = arch.controller

    def batch(seeds):
        theta0 = initial_weights(seeds, layout.n_weights, study.monte_carlo.weight_init)
        A, x0, omega, scenario = kernel_inputs(study.plant.plant(None), study.scenario,
                                               study.simulation, seeds)
        return kernels.simulate(layout, A, x0, omega, theta0, dt=study.simulation.dt,
                                n_steps=study.simulation.n_steps, sigma_e=c.sigma_e,
                                sigma_s=c.sigma_s, gamma=c.gamma, scenario=scenario)

    both, alone = batch([2, 5]), batch([5])
    assert both.cost[1] == alone.cost[0] and both.cost[0] != both.cost[1]
    again = trace.resimulate(study, "resnet", 5, None)
    assert again.metrics.cost[0] == alone.cost[0]
    assert trace.resimulate(study, "resnet", 5, None).metrics.cost[0] == again.metrics.cost[0]
