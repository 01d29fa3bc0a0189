"""A user's module through the real CLI: every ``params`` key read, and nothing its hash misses.

A key of ``[plant] params`` or ``[sweep.params]`` that the drift never reads is refused at
load, by name (exit 2, nothing written): it would change no run, and two grid points of it
would be bit-identical. A plant or reference module may import only numpy and math and read
no file: the study's hash covers the module's text alone, so a sibling module it imported
could change without the results folder's guard seeing it. Loading is checked with
``mc run`` (refusals) and ``mc status`` (accepted modules), neither of which runs a kernel
here.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from resnet_mc.pipeline.cli import app

from .conftest import mc_command, run_mc

#: A Python plant of two states whose module is ``plants/p.py``; PARAMS is its params table.
STUDY = """\
name = "user-module"

[plant]
kind = "python"
module = "plants/p.py"
params = { PARAMS }
x0 = [1.0, 0.5]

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

#: Reads params.a and params.b.
PLANT = """\
import numpy as np


def drift(x, params):
    return np.array([-params.a * x[0], -params.b * x[1]])
"""


def _study(folder: Path, module: str = PLANT, params: str = "a = 1.0, b = 2.0",
           sweep: str = "", files: dict[str, str] | None = None) -> Path:
    (folder / "plants").mkdir(exist_ok=True)
    (folder / "plants" / "p.py").write_text(module)
    for name, text in (files or {}).items():
        (folder / name).write_text(text)
    path = folder / "s.toml"
    path.write_text(STUDY.replace("PARAMS", params) + sweep)
    return path


def _snapshot(root: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
            for p in sorted(root.rglob("*")) if "__pycache__" not in p.parts}


def _refused(folder: Path, path: Path, *, env: dict[str, str] | None = None) -> str:
    """``mc run`` of ``path`` in a real process: exit 2, one line, nothing written."""
    before = _snapshot(folder)
    done = subprocess.run([*mc_command(), "run", str(path), "--results",
                           str(folder / "results"), "--quiet"], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "COLUMNS": "200",
                                                       **(env or {})})
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert "Traceback" not in done.stdout + done.stderr
    assert _snapshot(folder) == before  # no results folder, nothing beside the study changed
    return lines[0].removeprefix("error: ")


def _importable(folder: Path) -> dict[str, str]:
    """PYTHONPATH with ``folder`` first: the way such a module's import works."""
    return {"PYTHONPATH": os.pathsep.join(filter(None, [str(folder),
                                                         os.environ.get("PYTHONPATH")]))}


def _status(path: Path) -> tuple[int, str]:
    """``mc status`` of ``path`` in process: it loads the study (compiles the drift)."""
    result = CliRunner().invoke(app, ["status", str(path), "--results",
                                      str(path.parent / "results")],
                                env={"COLUMNS": "200"}, prog_name="mc")
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    return result.exit_code, result.output


# -- every params key is read -------------------------------------------------------------

def test_a_params_key_the_drift_never_reads_is_refused(tmp_path):
    path = _study(tmp_path, params="a = 1.0, b = 2.0, dleta = 5.0")
    assert _refused(tmp_path, path) == (
        f"{path}: plant.params.dleta: drift(x, params) of plants/p.py never reads "
        "params.dleta (it reads params.a, params.b), so its value would change no run: "
        "remove the key, or read it in drift")


def test_a_swept_params_key_the_drift_never_reads_is_refused(tmp_path):
    """Its two grid points would be bit-identical; the message names the [sweep.params] key."""
    path = _study(tmp_path, sweep="\n[sweep.params]\ndleta = [1.0, 2.0]\n")
    assert _refused(tmp_path, path) == (
        f"{path}: sweep.params.dleta: drift(x, params) of plants/p.py never reads "
        "params.dleta (it reads params.a, params.b), so its value would change no run: "
        "remove the key, or read it in drift")


def test_a_misspelt_key_names_what_the_drift_reads(tmp_path):
    """``dleta`` given, ``params.delta`` read: the key is refused before Numba's message."""
    module = PLANT.replace("-params.b * x[1]", "-params.b * x[1] * params.delta")
    path = _study(tmp_path, module, params="a = 1.0, b = 2.0, dleta = 5.0")
    code, output = _status(path)
    assert code == 2, output
    assert "plant.params.dleta: drift(x, params) of plants/p.py never reads params.dleta " \
           "(it reads params.a, params.b, and params.delta, not a key of params)" \
           in " ".join(output.split())


HELPERS = """\
import numpy as np


def _rate(p, k):
    return p.a * k


def _second(x, scale):
    return -getattr(scale, "b") * x[1]


def drift(x, params):
    return np.array([-_rate(params, 1.0) * x[0], _second(x, scale=params)])
"""

#: Modules whose drift reads every key (a, b), each its own way: accepted.
READS_EVERY_KEY = {
    "attributes": PLANT,
    "helpers, by position and keyword, and getattr": HELPERS,
    "constant indices": PLANT.replace("params.a", "params[0]").replace("params.b",
                                                                        "params[-1]"),
    "a key read only in a branch not taken at x0": PLANT.replace(
        "-params.b * x[1]", "-params.b * x[1] if x[0] > 0.0 else params.a * x[1]"),
    # mc cannot tell which keys these read, so it refuses none of them
    "unpacked": PLANT.replace("    return", "    a, b = params\n    return").replace(
        "params.a", "a").replace("params.b", "b"),
    "a variable index": PLANT.replace("params.a", "params[int(x[0] > 5.0)]"),
}


@pytest.mark.parametrize("name", list(READS_EVERY_KEY))
def test_what_counts_as_reading_a_key(tmp_path, name):
    code, output = _status(_study(tmp_path, READS_EVERY_KEY[name]))
    assert code == 0, output


def test_a_key_a_helper_never_reads_is_refused(tmp_path):
    """params passed on to a helper of the module is followed there, not taken as read."""
    module = HELPERS.replace('-getattr(scale, "b")', "-1.0")
    code, output = _status(_study(tmp_path, module))
    assert code == 2, output
    assert "plant.params.b: drift(x, params) of plants/p.py never reads params.b (it reads " \
           "params.a)" in " ".join(output.split())


# -- the hash sees the plant's code: numpy and math only ----------------------------------

SIBLING = """\
import numpy as np
from rates import A


def drift(x, params):
    return np.array([-A * params.a * x[0], -params.b * x[1]])
"""


def test_a_module_that_imports_a_sibling_is_refused(tmp_path):
    """It ran with PYTHONPATH, and its hash stayed the same when the sibling changed."""
    path = _study(tmp_path, SIBLING, files={"plants/rates.py": "A = 1.0\n"})
    message = _refused(tmp_path, path, env=_importable(tmp_path / "plants"))
    assert message == (
        f"{path}: plant.module: plants/p.py, line 2: the module imports rates; a plant or "
        "reference module may import only numpy and math and read no file, since the "
        "study's hash covers this file's text alone (a change elsewhere would go unseen): "
        "put what it needs in plants/p.py itself")


def test_a_reference_module_that_imports_a_sibling_is_refused(tmp_path):
    path = _study(tmp_path, files={"plants/rates.py": "W = 1.0\n", "plants/xd.py": (
        "import numpy as np\nimport rates\n\n\ndef xd(t):\n"
        "    return np.sin(rates.W * t) * np.ones(2), np.cos(rates.W * t) * np.ones(2)\n")})
    path.write_text(path.read_text().replace("omega = [1.0, 2.0]",
                                             'kind = "python"\nmodule = "plants/xd.py"'))
    message = _refused(tmp_path, path, env=_importable(tmp_path / "plants"))
    assert message.startswith(f"{path}: reference.module: plants/xd.py, line 2: the module "
                              "imports rates; a plant or reference module may import only "
                              "numpy and math"), message


#: A line added to the plant module -> what the refusal says the module does.
FOREIGN = {
    "import os": "line 1: the module imports os;",
    "import numpy, scipy": "line 1: the module imports scipy;",
    "from . import rates": "line 1: the module imports .rates;",
    "from .rates import A": "line 1: the module imports .rates;",
    "from numpy import loadtxt": "line 1: the module imports loadtxt from numpy, which reads "
                                 "a file;",
    "T = np.loadtxt('t.txt')": "line 1: the module calls np.loadtxt(), which reads a file;",
    "T = open('t.txt').read()": "line 1: the module calls open();",
    "R = __import__('rates')": "line 1: the module calls __import__();",
    "def later():\n    import rates\n    return rates.A": "line 2: the module imports rates;",
}


@pytest.mark.parametrize("line", list(FOREIGN))
def test_code_the_hash_would_not_see_is_refused(tmp_path, line):
    code, output = _status(_study(tmp_path, line + "\n" + PLANT))
    assert code == 2, output
    assert f"plant.module: plants/p.py, {FOREIGN[line]} a plant or reference module may " \
           "import only numpy and math" in " ".join(output.split()), output


@pytest.mark.parametrize("line", ["from __future__ import annotations", "import math",
                                  "from math import pi", "import numpy.linalg as la",
                                  "from numpy import sin, cos", "from numpy.linalg import norm"])
def test_numpy_and_math_may_be_imported(tmp_path, line):
    code, output = _status(_study(tmp_path, line + "\n" + PLANT))
    assert code == 0, output


def test_the_shipped_python_plants_load(tmp_path):
    """No false refusal of the shipped Python plants (lorenz.py, van_der_pol.py)."""
    studies = Path(__file__).resolve().parents[2] / "studies"
    for name in ("lorenz", "van-der-pol"):
        done = run_mc("status", studies / f"{name}.toml", "--results", tmp_path / "results")
        assert done.returncode == 0, done.stderr
