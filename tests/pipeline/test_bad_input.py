"""Bad input, one table: every refused study file and option exits 2 with one clear line.

Each case is a study file (the tiny study edited, or a folder, a missing or unreadable file,
a plant file beside it) or the options of a command on a stored study, with the key or
option its message must name and a phrase of what is allowed. Every case goes through the
CLI in process (no simulation) and must exit 2 with one message line — ``error: ...``, or
click's usage box around one line — naming both, with no traceback and nothing written: no
results folder for a study file, and the stored study, and every file beside it, unchanged
byte for byte for an option. A few cases run again in a real ``mc`` process.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

from resnet_mc.pipeline.cli import app

from .conftest import TINY_STUDY, run_mc
from .test_study import INVALID as EXISTING_CASES

BIG = 2**64  # beyond int64
NAN_PLANT = '{"A": [[NaN, 0, 0, 0, 0, 0]], "omega": [1.0], "xinit": [0.5]}'


def edit(*replacements: tuple[str, str], text: str = TINY_STUDY) -> str:
    """The tiny study with each ``(old, new)`` replaced once (``old`` must be in it)."""
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def swept(key: str, values: str, *, unset: str) -> str:
    """The tiny study with ``unset`` removed and ``[sweep] key = values``."""
    return edit((unset, "")) + f"\n[sweep]\n{key} = {values}\n"


@dataclass(frozen=True)
class StudyCase:
    """A refused study file ``s.toml`` (None: none; bytes: written as they are), the key its
    message names, a phrase of what is allowed, and the files beside it."""

    study: str | bytes | None
    key: str
    allowed: str
    files: tuple[tuple[str, str], ...] = ()
    folder: bool = False


def plant_file(content: str, allowed: str) -> StudyCase:
    """The tiny study on the plant of ``p.json``, which holds ``content``."""
    return StudyCase(edit(("seed = 3\nn = 3", 'file = "p.json"')), "plant.file", allowed,
                     files=(("p.json", content),))


def _grid(size: int) -> str:
    values = ", ".join(f"{1 + i / 100}" for i in range(size))
    return edit(("sigma_e = 2.0\n", ""), ("gamma = 1.0\n", "")) + (
        f"\n[sweep]\nsigma_e = [{values}]\ngamma = [{values}]\n")


#: A Python plant of three states (``p.py`` beside the study) reading params.a.
PYTHON_PLANT = edit(("seed = 3\nn = 3", 'kind = "python"\nmodule = "p.py"\n'
                     "params = { a = 1.0 }\nx0 = [1.0, 0.5, 0.2]"),
                    ("[simulation]", "[reference]\nomega = 1.0\n\n[simulation]"))
DRIFT = "import numpy as np\n\n\ndef drift(x, params):\n    return -params.a * x\n"


def python_plant(module: str, key: str, allowed: str, *, study: str = PYTHON_PLANT,
                 files: tuple[tuple[str, str], ...] = ()) -> StudyCase:
    """The tiny study on the Python plant of ``p.py``, which holds ``module``."""
    return StudyCase(study, key, allowed, files=(("p.py", module), *files))


FINITE = "must be a finite number"
NUMBER = "must be a number; got a boolean (true)"
STUDY_CASES: dict[str, StudyCase] = {
    # nan / inf in every float setting, set or swept
    "t_final nan": StudyCase(edit(("t_final = 0.3", "t_final = nan")),
                             "simulation.t_final", FINITE),
    "dt inf": StudyCase(edit(("dt = 1e-3", "dt = inf")), "simulation.dt", FINITE),
    "dt -inf": StudyCase(edit(("dt = 1e-3", "dt = -inf")), "simulation.dt", FINITE),
    "sigma_e nan": StudyCase(edit(("sigma_e = 2.0", "sigma_e = nan")), "controller.sigma_e",
                             FINITE),
    "sigma_s inf": StudyCase(edit(("sigma_s = 2.0", "sigma_s = inf")), "controller.sigma_s",
                             FINITE),
    "gamma -inf": StudyCase(edit(("gamma = 1.0", "gamma = -inf")), "controller.gamma", FINITE),
    "sigma_theta nan": StudyCase(
        edit(("gamma = 1.0", 'gamma = 1.0\nadaptation = "e-mod"\nsigma_theta = nan')),
        "controller.sigma_theta", FINITE),
    "q nan": StudyCase(TINY_STUDY + "\n[cost]\nq = nan\n", "cost.q", FINITE),
    "r inf": StudyCase(TINY_STUDY + "\n[cost]\nr = inf\n", "cost.r", FINITE),
    "weight_init nan": StudyCase(edit(("weight_init = 0.05", "weight_init = nan")),
                                 "monte_carlo.weight_init", FINITE),
    "architecture's sigma_e inf": StudyCase(edit(('kind = "none"', 'kind = "none"\nsigma_e = inf')),
                                            "architecture[2] (none).sigma_e", FINITE),
    "swept sigma_e nan": StudyCase(swept("sigma_e", "[2.0, nan]", unset="sigma_e = 2.0\n"),
                                   "sweep.sigma_e[1]", FINITE),
    "swept dt inf": StudyCase(swept("dt", "[1e-3, inf]", unset="dt = 1e-3\n"), "sweep.dt[1]",
                              FINITE),
    "swept weight_init -inf": StudyCase(
        swept("weight_init", "[-inf]", unset="weight_init = 0.05\n"), "sweep.weight_init[0]",
        FINITE),
    "swept q nan": StudyCase(TINY_STUDY + "\n[sweep]\nq = [nan]\n", "sweep.q[0]", FINITE),
    "integer beyond a float": StudyCase(edit(("gamma = 1.0", f"gamma = {10**400}")),
                                        "controller.gamma", FINITE),
    # booleans where numbers go
    "t_final true": StudyCase(edit(("t_final = 0.3", "t_final = true")), "simulation.t_final",
                              NUMBER),
    "gamma true": StudyCase(edit(("gamma = 1.0", "gamma = true")), "controller.gamma", NUMBER),
    "swept sigma_e true": StudyCase(swept("sigma_e", "[2.0, true]", unset="sigma_e = 2.0\n"),
                                    "sweep.sigma_e[1]", NUMBER),
    "n true": StudyCase(edit(("n = 3", "n = true")), "plant.n",
                        "must be an integer >= 1; got a boolean (true)"),
    "width true": StudyCase(edit(("width = 3", "width = true")), "architecture[0] (resnet).width",
                            "must be an integer >= 1; got a boolean (true)"),
    "seeds true": StudyCase(edit(("seeds = 6", "seeds = true")), "monte_carlo.seeds",
                            "[first, last_exclusive] with 0 <= first < last; got a boolean"),
    "plant seed true": StudyCase(edit(("seed = 3", "seed = true")), "plant.seed",
                                 "a seed or [first, last_exclusive]"),
    "swept plant_seed true": StudyCase(swept("plant_seed", "[0, true]", unset="seed = 3\n"),
                                       "sweep.plant_seed[1]", "must be a plant seed"),
    # the horizon and the step
    "t_final zero": StudyCase(edit(("t_final = 0.3", "t_final = 0.0")), "simulation.t_final",
                              "must be > 0; got 0.0"),
    "t_final negative": StudyCase(edit(("t_final = 0.3", "t_final = -1.0")),
                                  "simulation.t_final", "must be > 0; got -1.0"),
    "t_final / dt not whole": StudyCase(edit(("dt = 1e-3", "dt = 0.07")), "simulation.dt",
                                        "t_final / dt must be a whole number of steps"),
    "too many steps": StudyCase(edit(("dt = 1e-3", "dt = 1e-300")), "simulation.dt",
                                "at most 100000000 steps per run"),
    # sizes
    "n zero": StudyCase(edit(("n = 3", "n = 0")), "plant.n", "must be an integer >= 1; got 0"),
    "n a million": StudyCase(edit(("n = 3", "n = 1000000")), "plant.n",
                             "must be an integer <= 1000 (the plant's A is n x 6n)"),
    "width beyond the weights": StudyCase(edit(("width = 3", "width = 100000000")),
                                          "architecture[0] (resnet).width",
                                          "must be an integer <= 1000000"),
    "too many layers": StudyCase(edit(("width = 3", "width = 3\nhidden_layers = 999999")),
                                 "architecture[0] (resnet)",
                                 "more than 1000000 weights"),
    "too many weights": StudyCase(edit(("width = 3", "width = 1000000")),
                                  "architecture[0] (resnet)",
                                  "the network has 12000000 weights"),
    "too many grid points": StudyCase(_grid(101), "sweep",
                                      "10201 grid points (101 x 101); at most 10000"),
    "too many runs": StudyCase(edit(("seeds = 6", "seeds = 9223372036854775807")),
                               "monte_carlo.seeds", "at most 10000000 runs per study"),
    # seeds beyond int64
    "seeds beyond int64": StudyCase(edit(("seeds = 6", f"seeds = [0, {BIG}]")),
                                    "monte_carlo.seeds", "each at most 9223372036854775807"),
    "plant seed beyond int64": StudyCase(edit(("seed = 3", f"seed = {BIG}")), "plant.seed",
                                         "each at most 9223372036854775807"),
    "swept plant seed beyond int64": StudyCase(
        swept("plant_seed", f"[0, {BIG}]", unset="seed = 3\n"), "sweep.plant_seed[1]",
        "at most 9223372036854775807"),
    "swept plant range beyond int64": StudyCase(
        swept("plant_seed", f"{{first = 0, last_exclusive = {BIG}}}", unset="seed = 3\n"),
        "sweep.plant_seed.last_exclusive", "must be an integer <= 9223372036854775807"),
    # plant files
    "plant file with NaN": plant_file(NAN_PLANT, "A, omega and xinit must be finite numbers"),
    "plant file of wrong shapes": plant_file(
        '{"A": [[0.1, 0.2]], "omega": [1.0], "xinit": [0.5]}',
        "need A (n, 6n), omega (n,), xinit (n,)"),
    "plant file with true": plant_file(
        '{"A": [[true, 0, 0, 0, 0, 0]], "omega": [1.0], "xinit": [0.5]}',
        "must hold numbers only"),
    "plant file with strings": plant_file(
        '{"A": [["0.1", 0, 0, 0, 0, 0]], "omega": [1.0], "xinit": [0.5]}',
        "must hold numbers only"),
    "plant file missing": StudyCase(edit(("seed = 3\nn = 3", 'file = "p.json"')), "plant.file",
                                    "no such plant file"),
    # Python plants: every params key read, numpy and math the only imports
    "params key never read": python_plant(
        DRIFT, "plant.params.dleta", "never reads params.dleta (it reads params.a)",
        study=PYTHON_PLANT.replace("{ a = 1.0 }", "{ a = 1.0, dleta = 5.0 }")),
    "swept params key never read": python_plant(
        DRIFT, "sweep.params.dleta", "never reads params.dleta (it reads params.a)",
        study=PYTHON_PLANT + "\n[sweep.params]\ndleta = [1.0, 2.0]\n"),
    "plant module imports a sibling": python_plant(
        DRIFT.replace("import numpy as np", "import numpy as np\nfrom rates import K"),
        "plant.module", "p.py, line 2: the module imports rates; a plant or reference module "
        "may import only numpy and math", files=(("rates.py", "K = 1.0\n"),)),
    # architectures without weights, frozen networks
    "identity with a width": StudyCase(edit(('kind = "none"', 'kind = "identity"\nwidth = 3')),
                                       "architecture[2] (none).width",
                                       'kind = "identity" has Φ(x) = x, no weights; remove'),
    "frozen with e-mod": StudyCase(
        edit(("gamma = 1.0", 'gamma = 0.0\nadaptation = "e-mod"\nsigma_theta = 1.0')),
        "controller.gamma", 'a frozen network has adaptation = "gradient"'),
    # the study file itself
    "study file a folder": StudyCase(None, "s.toml", "is a folder; expected a study file",
                                     folder=True),
    "study file missing": StudyCase(None, "s.toml", "no such study file"),
    "study file unreadable": StudyCase(b"\xff\xfe name = 1", "s.toml",
                                       "cannot read the study file"),
    "study file not TOML": StudyCase("name = \n", "s.toml", "not valid TOML"),
    "integer of 5000 digits": StudyCase(edit(("gamma = 1.0", "gamma = " + "9" * 5000)),
                                        "s.toml", "not valid TOML: an integer of more than"),
    # and every case test_study.py refuses
    **{f"existing: {name}": StudyCase(edit(replacement), key, words)
       for name, (replacement, key, words) in EXISTING_CASES.items()},
}

#: Options on the stored tiny study: (command and options, option named, what is allowed).
#: The study is put after the command, and ``--results`` the stored folder unless given.
OPTION_CASES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "--seeds 5:3": (("run", "--seeds", "5:3"), "--seeds 5:3",
                    "not a non-empty part of the study's seeds 0:6"),
    "--seeds a:b": (("run", "--seeds", "a:b"), "--seeds 'a:b'", "expected A:B"),
    "--seeds beyond the study": (("run", "--seeds", f"0:{BIG}"), f"--seeds 0:{BIG}",
                                 "the study's seeds 0:6"),
    "--jobs 0": (("run", "--jobs", "0"), "'--jobs'", "greater than or equal to 1"),
    "--jobs -1": (("run", "--jobs", "-1"), "'--jobs'", "greater than or equal to 1"),
    "--jobs beyond int": (("run", "--jobs", str(BIG)), "'--jobs'", "less than or equal to 4096"),
    "--arch not in the study": (("run", "--arch", "transformer"), "--arch 'transformer'",
                                "it has resnet, shallow-4, none"),
    "--batch-size 0": (("run", "--batch-size", "0"), "'--batch-size'",
                       "greater than or equal to 1"),
    "--backend unknown": (("run", "--backend", "mpi"), "--backend 'mpi'",
                          "expected one of loky, dask, ray"),
    "run --results a file": (("run", "--results", "{file}"), "--results", "is a file; expected "
                             "a folder"),
    "run --results under a file": (("run", "--results", "{file}/sub"), "--results",
                                   "is a file; expected a folder"),
    "status --results a file": (("status", "--results", "{file}"), "--results",
                                "is a file; expected a folder"),
    "report --results a file": (("report", "--results", "{file}"), "--results",
                                "is a file; expected a folder"),
    "trace --seed outside": (("trace", "--arch", "none", "--seed", "6"), "--seed 6",
                             "has Monte Carlo seeds 0 to 5"),
    "trace --seed -1": (("trace", "--arch", "none", "--seed", "-1"), "'--seed'",
                        "greater than or equal to 0"),
    "trace --arch not in the study": (("trace", "--arch", "rnn", "--seed", "0"), "--arch 'rnn'",
                                      "it has resnet, shallow-4, none"),
    "trace --every 0": (("trace", "--arch", "none", "--seed", "0", "--every", "0"), "'--every'",
                        "greater than or equal to 1"),
    "trace --every beyond the run": (("trace", "--arch", "none", "--seed", "0", "--every",
                                      str(BIG)), f"--every {BIG}", "runs 300 steps; expected "
                                     "1 to 300"),
    "trace --weights foo": (("trace", "--arch", "resnet", "--seed", "0", "--weights", "foo"),
                            "--weights 'foo'", "expected a count of weights (e.g. 10) or all"),
    "trace --weights ²": (("trace", "--arch", "resnet", "--seed", "0", "--weights", "²"),
                          "--weights '²'", "expected a count of weights (e.g. 10) or all"),
    "trace --plant-seed outside": (("trace", "--arch", "none", "--seed", "0", "--plant-seed",
                                    "5"), "--plant-seed 5", "has plant seeds 3..3"),
    "trace --output a folder": (("trace", "--arch", "none", "--seed", "0", "--output",
                                 "{folder}"), "--output", "is a folder; expected a file"),
    "trace --results a file": (("trace", "--arch", "none", "--seed", "0", "--results",
                                "{file}"), "--results", "is a file; expected a folder"),
}

#: Cases run again in a real process, for what a user sees at COLUMNS=200.
IN_A_PROCESS = ("t_final nan", "--jobs 0", "run --results a file")


def test_at_least_thirty_cases():
    assert len(STUDY_CASES) + len(OPTION_CASES) >= 30


def _message(output: str) -> str:
    """The one message line of a refusal: ``error: ...``, or the line of click's usage box."""
    lines = [line.strip() for line in output.strip().splitlines()]
    assert "Traceback" not in output, output
    if lines and lines[0].startswith("error: "):
        assert len(lines) == 1, output
        return lines[0].removeprefix("error: ")
    boxed = [line.strip("│ ") for line in lines if line.startswith("│")]
    assert lines[0].startswith("Usage: mc ") and len(boxed) == 1, output
    return boxed[0]


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` and each file's bytes (None for a folder)."""
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
            for p in sorted(root.rglob("*"))}


def _invoke(*args: str | Path) -> tuple[int, str]:
    result = CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "200"},
                                prog_name="mc")
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    return result.exit_code, result.output


def _write_study(folder: Path, case: StudyCase) -> Path:
    path = folder / "s.toml"
    if case.folder:
        path.mkdir()
    elif isinstance(case.study, bytes):
        path.write_bytes(case.study)
    elif case.study is not None:
        path.write_text(case.study)
    for name, content in case.files:
        (folder / name).write_text(content)
    return path


@pytest.mark.parametrize("name", list(STUDY_CASES))
def test_a_bad_study_file_is_refused(tmp_path, name):
    case = STUDY_CASES[name]
    path = _write_study(tmp_path, case)
    before = _snapshot(tmp_path)
    code, output = _invoke("run", path, "--results", tmp_path / "results", "--quiet")
    message = _message(output)
    assert code == 2, output
    assert case.key in message and case.allowed in message, message
    assert _snapshot(tmp_path) == before


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> Path:
    """A folder with the tiny study, two of its runs stored, a file and an empty folder."""
    root = tmp_path_factory.mktemp("stored")
    (root / "tiny.toml").write_text(TINY_STUDY)
    done = run_mc("run", root / "tiny.toml", "--results", root / "results", "--arch", "none",
                  "--seeds", "0:2", "--jobs", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    (root / "a-file").write_text("not a folder")
    (root / "a-folder").mkdir()
    return root


def _option_args(stored: Path, name: str) -> list[str]:
    command, *options = OPTION_CASES[name][0]
    options = [o.format(file=stored / "a-file", folder=stored / "a-folder") for o in options]
    if "--results" not in options:
        options += ["--results", str(stored / "results")]
    return [command, str(stored / "tiny.toml"), *options]


@pytest.mark.parametrize("name", list(OPTION_CASES))
def test_a_bad_option_is_refused(stored, name):
    _, option, allowed = OPTION_CASES[name]
    before = _snapshot(stored)
    code, output = _invoke(*_option_args(stored, name))
    message = _message(output)
    assert code == 2, output
    assert option in message and allowed in message, message
    assert _snapshot(stored) == before


@pytest.mark.parametrize("name", IN_A_PROCESS)
def test_in_a_real_process(tmp_path, stored, name):
    if name in STUDY_CASES:
        case = STUDY_CASES[name]
        args: list[str | Path] = ["run", _write_study(tmp_path, case), "--results",
                                  tmp_path / "results", "--quiet"]
        key, allowed, root = case.key, case.allowed, tmp_path
    else:
        args = list(_option_args(stored, name))
        (_, key, allowed), root = OPTION_CASES[name], stored
    before = _snapshot(root)
    done = run_mc(*args)
    assert done.returncode == 2 and done.stdout == "", done.stdout + done.stderr
    message = _message(done.stderr)
    assert key in message and allowed in message, message
    assert _snapshot(root) == before
