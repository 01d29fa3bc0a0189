"""Study files: the shipped studies, the canonical form, and every validation error.

Validation errors go through the real CLI (in process, with typer's runner, and once as a
subprocess): one message naming the file, the key and what is allowed; exit status 2; no
traceback; nothing written.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from resnet_mc import kernels
from resnet_mc.pipeline.cli import app
from resnet_mc.pipeline.study import StudyError, describe_changes, load_study

from .conftest import TINY_STUDY, run_mc

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def test_shipped_studies_load():
    table1 = load_study(STUDIES / "paper-table1.toml")
    assert [a.name for a in table1.architectures] == [
        "resnet", "fully-connected", "shallow-10", "shallow-100", "none"]
    weights = {a.name: kernels.network_layout(a.kind, table1.plant.n, **a.layout_args()).n_weights
               for a in table1.architectures}
    assert weights == {"resnet": 2000, "fully-connected": 2000, "shallow-10": 200,
                       "shallow-100": 2000, "none": 0}
    assert (table1.simulation.t_final, table1.simulation.dt) == (10.0, 5e-4)
    assert table1.simulation.n_steps == 20_000
    assert len(table1.monte_carlo.seed_range()) == 10_000

    emod = load_study(STUDIES / "paper-emod.toml").architecture("resnet").controller
    assert (emod.adaptation, emod.sigma_theta, emod.sigma_e, emod.sigma_s) == ("e-mod", 1, 20, 0)

    authors = load_study(STUDIES / "authors-code.toml")
    c = authors.architecture("resnet").controller
    assert (c.sigma_e, c.sigma_s, c.gamma, c.gradient_layout) == (10, 0, 5, "authors-code")
    assert (authors.simulation.dt, authors.monte_carlo.weight_init) == (0.01, 0.5)
    assert authors.plant.plant_seeds() == [None]
    plant = authors.plant.plant(None)
    assert plant.A.shape == (10, 60) and plant.n == 10

    smoke = load_study(STUDIES / "smoke.toml")
    assert smoke.n_runs <= 64


#: The hash of every shipped study, pinned: their runs are stored under these hashes, and a
#: new setting at its default must leave a study's canonical form (and hash) as it was. The
#: Python plants' (lorenz, van-der-pol) hash their modules' text, as they did at aa21adc.
SHIPPED_HASHES = {
    "ablation.toml": "37dec7d01396bf15",
    "authors-code.toml": "5e585de8e6e5b13d",
    "duffing.toml": "07d7013aa1971329",
    "harvested-predator-prey.toml": "dae2407794eb07e7",
    "init-scale.toml": "3d3acfa68dec9545",
    "lorenz.toml": "db8a6c05e5edebf6",
    "paper-emod.toml": "9392e3c58f403b20",
    "paper-table1.toml": "36f6f52ed1d4df32",
    "robustness.toml": "6b605998eab34a24",
    "sensitivity.toml": "b804155a90c09b85",
    "smoke.toml": "7962af9ed4bd1ae9",
    "van-der-pol.toml": "bedc34c6818e593e",
}


#: ... and of their grid points (the ``study_hash`` of their rows): the SHA-256 of the points'
#: hashes joined by spaces, first 16 hex digits.
SHIPPED_POINT_HASHES = {
    "ablation.toml": "b7ddfd98021ac2b9",
    "authors-code.toml": "21871a0c6b914662",
    "duffing.toml": "6502d2388ec47c8f",
    "harvested-predator-prey.toml": "2647b836d72d77ce",
    "init-scale.toml": "40048f795904431f",
    "lorenz.toml": "120702657296ec2e",
    "paper-emod.toml": "ccd01babf76e6e15",
    "paper-table1.toml": "901cea39e3be3f0e",
    "robustness.toml": "00bf265c98f1900b",
    "sensitivity.toml": "fff3792aecc8d43a",
    "smoke.toml": "2a33547b341b2eda",
    "van-der-pol.toml": "9b667c7e5bf24954",
}


def test_shipped_studies_keep_their_hashes():
    assert sorted(SHIPPED_HASHES) == sorted(path.name for path in STUDIES.glob("*.toml"))
    studies = {name: load_study(STUDIES / name) for name in SHIPPED_HASHES}
    assert {name: study.hash for name, study in studies.items()} == SHIPPED_HASHES
    points = {name: hashlib.sha256(" ".join(p.hash for p in study.grid_points()).encode())
              .hexdigest()[:16] for name, study in studies.items()}
    assert points == SHIPPED_POINT_HASHES


@pytest.mark.parametrize(("key", "vocabulary"), [
    ("adaptation", kernels.ADAPTATION_LAWS), ("gradient_layout", kernels.GRADIENT_LAYOUTS)])
def test_study_files_take_exactly_the_kernels_vocabulary(tmp_path, key, vocabulary):
    """Every name the kernels know loads; another is refused with the kernels' list."""
    for name in vocabulary:
        text = TINY_STUDY.replace("[controller]\n", f'[controller]\n{key} = "{name}"\n')
        if key == "adaptation" and name == "projection":
            text = text.replace("[controller]\n", "[controller]\ntheta_bar = 1.0\n")
        elif key == "adaptation" and name != "gradient":
            text = text.replace("[controller]\n", "[controller]\nsigma_theta = 0.5\n")
        controller = load_study(_study(tmp_path, text)).architectures[0].controller
        assert getattr(controller, key) == name
    text = TINY_STUDY.replace("[controller]\n", f'[controller]\n{key} = "lasso"\n')
    with pytest.raises(StudyError) as refused:
        load_study(_study(tmp_path, text))
    assert all(repr(name) in str(refused.value) or name in str(refused.value)
               for name in vocabulary), str(refused.value)


def test_architecture_kinds_are_the_kernels(tmp_path):
    """Each kind the kernels build loads from a study file; another is refused."""
    for kind in kernels.NETWORK_KINDS:
        block = f'[[architecture]]\nname = "a"\nkind = "{kind}"\n'
        if kind in ("resnet", "fully-connected"):
            block += "blocks = 2\nwidth = 3\n"
        elif kind == "shallow":
            block += "width = 3\n"
        text = TINY_STUDY.split("[[architecture]]")[0] + block
        assert load_study(_study(tmp_path, text)).architectures[0].kind == kind
    text = TINY_STUDY.split("[[architecture]]")[0] + '[[architecture]]\nname = "a"\nkind = "rnn"\n'
    with pytest.raises(StudyError, match="kind"):
        load_study(_study(tmp_path, text))


def _study(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_canonical_form_fills_defaults_and_ignores_description(tmp_path):
    explicit = TINY_STUDY.replace("gamma = 1.0", 'gamma = 1.0\nadaptation = "gradient"\n'
                                  'sigma_theta = 0.0\ngradient_layout = "consistent"')
    explicit = explicit.replace('description = "pipeline tests"', 'description = "other"')
    explicit = explicit + "\n[cost]\nq = 1.0\nr = 0.01\n"
    a = load_study(_study(tmp_path, TINY_STUDY, "a.toml"))
    b = load_study(_study(tmp_path, explicit, "b.toml"))
    assert a.canonical() == b.canonical() and a.hash == b.hash
    c = load_study(_study(tmp_path, TINY_STUDY.replace("sigma_e = 2.0", "sigma_e = 3.0"), "c"))
    assert c.hash != a.hash
    assert describe_changes(a.canonical(), c.canonical()) == [
        f"architecture {name}.controller.sigma_e: 2.0 -> 3.0"
        for name in ("none", "resnet", "shallow-4")]


def test_architecture_overrides_controller(tmp_path):
    text = TINY_STUDY.replace('name = "none"\nkind = "none"',
                              'name = "none"\nkind = "none"\nsigma_e = 5.0')
    study = load_study(_study(tmp_path, text))
    assert study.architecture("none").controller.sigma_e == 5.0
    assert study.architecture("resnet").controller.sigma_e == 2.0


def test_plant_seed_range(tmp_path):
    study = load_study(_study(tmp_path, TINY_STUDY.replace("seed = 3", "seed = [2, 5]")))
    assert study.plant.plant_seeds() == [2, 3, 4]
    assert study.n_runs == 3 * 3 * 6


# (replace this, with that) -> the key and words the message must contain
INVALID = {
    "dt <= 0": (("dt = 1e-3", "dt = 0.0"), "simulation.dt", "must be > 0"),
    "dt negative": (("dt = 1e-3", "dt = -1e-3"), "simulation.dt", "must be > 0"),
    "dt > t_final": (("dt = 1e-3", "dt = 0.5"), "simulation.dt", "must not exceed"),
    "dt not dividing": (("dt = 1e-3", "dt = 0.07"), "simulation.dt", "whole number of steps"),
    "unknown kind": (('kind = "shallow"', 'kind = "deep"'), "architecture[1] (shallow-4).kind",
                     "allowed: resnet, fully-connected, shallow, identity, none"),
    "missing key": (("sigma_e = 2.0\n", ""), "controller.sigma_e", "missing; required"),
    "mistyped key": (("sigma_e = 2.0", "sigam_e = 2.0"), "controller.sigam_e",
                     "did you mean 'sigma_e'"),
    "unknown key": (("[monte_carlo]", "[monte_carlo]\nparallel = true"),
                    "monte_carlo.parallel", "allowed in [monte_carlo]: seeds, weight_init"),
    "unknown table": (("[controller]", "[controler]\n[controller]"), "controler",
                      "did you mean 'controller'"),
    "wrong type (string)": (("gamma = 1.0", 'gamma = "1.0"'), "controller.gamma",
                            "must be a number; got a string"),
    "wrong type (float width)": (("width = 4", "width = 4.5"), "architecture[1] (shallow-4).width",
                                 "must be an integer >= 1"),
    "wrong type (seeds)": (("seeds = 6", 'seeds = "6"'), "monte_carlo.seeds",
                           "[first, last_exclusive]"),
    "empty seed range": (("seeds = 6", "seeds = [5, 5]"), "monte_carlo.seeds",
                         "0 <= first < last"),
    "width zero": (("width = 3", "width = 0"), "architecture[0] (resnet).width",
                   "must be an integer >= 1"),
    "shallow with blocks": (("width = 4", "width = 4\nblocks = 2"),
                            "architecture[1] (shallow-4).blocks", "one block of one hidden layer"),
    "none with width": (('kind = "none"', 'kind = "none"\nwidth = 3'),
                        "architecture[2] (none).width", 'kind = "none" has no network'),
    "unknown adaptation": (("gamma = 1.0", 'gamma = 1.0\nadaptation = "emod"'),
                           "controller.adaptation", "allowed: gradient, e-mod, sigma-mod"),
    "sigma_theta unused": (("gamma = 1.0", "gamma = 1.0\nsigma_theta = 1.0"),
                           "controller.sigma_theta", 'adaptation = "gradient" does not use it'),
    "duplicate name": (('name = "none"', 'name = "resnet"'), "architecture[2] (resnet).name",
                       "duplicate architecture name"),
    "bad study name": (('name = "tiny"', 'name = "../tiny"'), "name", "not a valid name"),
    "plant seed and file": (("seed = 3", 'seed = 3\nfile = "p.json"'), "plant",
                            "exactly one of seed"),
    "missing table": (("[simulation]\nt_final = 0.3\ndt = 1e-3\n", ""), "simulation",
                      "missing; required: a [simulation] table"),
}


@pytest.mark.parametrize("case", list(INVALID), ids=list(INVALID))
def test_validation_error_through_cli(tmp_path, case):
    (old, new), key, words = INVALID[case]
    assert old in TINY_STUDY
    path = _study(tmp_path, TINY_STUDY.replace(old, new, 1))
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert caught.value.key == key
    results = tmp_path / "results"
    result = CliRunner().invoke(app, ["run", str(path), "--results", str(results)])
    assert result.exit_code == 2, result.output
    message = " ".join(result.output.split())
    assert f"{path}: {key}: " in message and words in message
    assert "Traceback" not in result.output
    assert not results.exists()


def test_plant_file_that_does_not_fit_n(tmp_path):
    (tmp_path / "p.json").write_text('{"A": [[0.1, 0.2]], "omega": [1.0], "xinit": [0.5]}')
    text = TINY_STUDY.replace("seed = 3\nn = 3", 'file = "p.json"')
    with pytest.raises(StudyError, match=r"plant.file: .*shapes do not fit.*need A \(n, 6n\)"):
        load_study(_study(tmp_path, text))
    good = tmp_path / "good.json"
    rng = np.random.default_rng(0)
    good.write_text(f'{{"A": {rng.uniform(size=(2, 12)).tolist()}, "omega": [1.0, 2.0],'
                    ' "xinit": [0.5, 0.1]}')
    text = TINY_STUDY.replace("seed = 3\nn = 3", 'file = "good.json"\nn = 3')
    with pytest.raises(StudyError, match=r"plant.n: plant.n = 3 does not fit good.json"):
        load_study(_study(tmp_path, text))


def test_file_errors(tmp_path):
    with pytest.raises(StudyError, match="no such study file"):
        load_study(tmp_path / "missing.toml")
    with pytest.raises(StudyError, match="not valid TOML"):
        load_study(_study(tmp_path, "name = \n"))


def test_validation_error_in_a_real_process(tmp_path):
    path = _study(tmp_path, TINY_STUDY.replace("dt = 1e-3", "dt = -1.0"))
    done = run_mc("run", path, "--results", tmp_path / "results")
    assert done.returncode == 2
    assert re.search(r"s\.toml: simulation\.dt: must be > 0; got -1\.0", done.stderr)
    assert "Traceback" not in done.stderr + done.stdout
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize(("option", "words"), [
    (["--seeds", "3"], "expected A:B"),
    (["--seeds", "4:100"], "not a non-empty part of the study's seeds 0:6"),
    (["--arch", "transformer"], "has no such architecture; it has resnet, shallow-4, none"),
])
def test_bad_options(tiny, tmp_path, option, words):
    results = tmp_path / "results"
    result = CliRunner().invoke(app, ["run", str(tiny), "--results", str(results), *option])
    assert result.exit_code == 2
    assert words in " ".join(result.output.split())
    assert not results.exists()
