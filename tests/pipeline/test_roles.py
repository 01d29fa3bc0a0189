"""The ``[report]`` table: roles declared or defaulted where unambiguous, never the hash."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from resnet_mc.pipeline.study import StudyError, load_study
from tests.pipeline.conftest import run_mc

STUDIES = Path(__file__).resolve().parents[2] / "studies"

#: The hash of every shipped study as it was at aa21adc, before ``[report]`` tables: stored
#: results are matched by hash, so declaring roles must not change one.
HASHES_AT_AA21ADC = {
    "ablation": "37dec7d01396bf15",
    "authors-code": "5e585de8e6e5b13d",
    "duffing": "07d7013aa1971329",  # issue 28's examples, after aa21adc: their hashes as made
    "harvested-predator-prey": "dae2407794eb07e7",
    "init-scale": "3d3acfa68dec9545",
    "lorenz": "db8a6c05e5edebf6",
    "paper-emod": "9392e3c58f403b20",
    "paper-table1": "36f6f52ed1d4df32",
    "robustness": "6b605998eab34a24",
    "sensitivity": "b804155a90c09b85",
    "smoke": "7962af9ed4bd1ae9",
    "van-der-pol": "bedc34c6818e593e",
}

BASE = """\
name = "roles"

[plant]
seed = 0
n = 4

[simulation]
t_final = 0.1
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 2
weight_init = 0.05
"""


def arch(name: str, kind: str, **extra: object) -> str:
    layout = {} if kind in ("none", "identity") else {"blocks": 2, "width": 4}
    if kind == "shallow":
        layout = {"width": 8}
    body = {**layout, **extra}
    lines = [f'name = "{name}"', f'kind = "{kind}"', *(f"{k} = {v}" for k, v in body.items())]
    return "\n[[architecture]]\n" + "\n".join(lines) + "\n"


def study(tmp_path: Path, *archs: str, report: str = "") -> Path:
    path = tmp_path / "roles.toml"
    path.write_text(BASE + "".join(archs) + (f"\n[report]\n{report}\n" if report else ""))
    return path


def test_shipped_studies_keep_their_hashes():
    found = {p.stem: load_study(p).hash for p in sorted(STUDIES.glob("*.toml"))}
    assert found == HASHES_AT_AA21ADC


def test_a_report_table_does_not_change_the_hash(tmp_path):
    plain = load_study(study(tmp_path, arch("resnet", "resnet"), arch("fc", "fully-connected")))
    declared = load_study(study(tmp_path, arch("resnet", "resnet"), arch("fc", "fully-connected"),
                                report='subject = "resnet"\ncomparator = "fc"\n'
                                       'reference = "paper-table1"'))
    assert declared.hash == plain.hash
    assert declared.canonical() == plain.canonical()
    assert (plain.roles.reference, declared.roles.reference) == (None, "paper-table1")


def test_defaults_where_unambiguous():
    roles = load_study(STUDIES / "smoke.toml").roles
    assert (roles.subject, roles.comparator, roles.baseline, roles.frozen, roles.identity,
            roles.reference) == ("resnet", "fully-connected", "none", None, None, None)


def test_defaults_do_not_depend_on_table_order(tmp_path):
    """The adaptive ResNet is the subject and the adaptive DNN the comparator even where a
    frozen one of each is listed first."""
    path = study(tmp_path, arch("resnet-frozen", "resnet", gamma=0.0),
                 arch("fc-frozen", "fully-connected", gamma=0.0), arch("identity", "identity"),
                 arch("fc", "fully-connected"), arch("resnet", "resnet"), arch("none", "none"))
    roles = load_study(path).roles
    assert (roles.subject, roles.comparator, roles.baseline, roles.frozen, roles.identity) == (
        "resnet", "fc", "none", "resnet-frozen", "identity")


def test_shipped_paper_studies_declare_their_reference():
    declared = {p.stem: load_study(p).roles.reference for p in sorted(STUDIES.glob("*.toml"))}
    assert declared == {
        "ablation": "paper-table1", "authors-code": None, "duffing": None,
        "harvested-predator-prey": None, "init-scale": "paper-table1",
        "lorenz": None, "paper-emod": "paper-emod", "paper-table1": "paper-table1",
        "robustness": "robustness", "sensitivity": "paper-table1", "smoke": None,
        "van-der-pol": None}


def test_ablation_declares_every_role():
    roles = load_study(STUDIES / "ablation.toml").roles
    assert (roles.subject, roles.comparator, roles.baseline, roles.frozen, roles.identity) == (
        "resnet", "fully-connected", "none", "resnet-frozen", "identity")


def test_a_declared_role_wins_over_the_default(tmp_path):
    path = study(tmp_path, arch("resnet", "resnet"), arch("resnet-wide", "resnet", width=6),
                 arch("fc", "fully-connected"), report='subject = "resnet-wide"')
    roles = load_study(path).roles
    assert (roles.subject, roles.comparator) == ("resnet-wide", "fc")


# case -> (architectures, [report] body, the message's key, what the message must say)
REFUSALS = {
    "two adaptive ResNets": (
        (arch("resnet", "resnet"), arch("resnet-b", "resnet", width=6)), "",
        "report.subject", 'ambiguous: the study has 2 adaptive (gamma > 0) ResNets '
                          "('resnet', 'resnet-b'); say which one its report is about: "
                          '[report] subject = "resnet"'),
    "two adaptive DNNs": (
        (arch("resnet", "resnet"), arch("fc", "fully-connected"),
         arch("fc-b", "fully-connected", width=6)), "",
        "report.comparator", "[report] comparator = \"fc\""),
    "a name not in the study": (
        (arch("resnet", "resnet"),), 'subject = "resnet-x"',
        "report.subject", "'resnet-x' is not an architecture of the study; its "
                          "architectures: resnet"),
    "one network in two roles": (
        (arch("resnet", "resnet"), arch("fc", "fully-connected")), 'comparator = "resnet"',
        "report.comparator", "'resnet' is already the subject"),
    "an unknown reference": (
        (arch("resnet", "resnet"),), 'reference = "paper-table2"',
        "report.reference", "unknown reference 'paper-table2'; allowed: paper-table1"),
    "an unknown key": (
        (arch("resnet", "resnet"),), 'subjet = "resnet"',
        "report.subjet", "unknown key (did you mean 'subject'?)"),
    "not a string": (
        (arch("resnet", "resnet"),), "subject = 3",
        "report.subject", "must be a string; got an integer (3)"),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_refusals_name_the_key_and_the_fix(tmp_path, case):
    archs, report, key, message = REFUSALS[case]
    path = study(tmp_path, *archs, report=report)
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert caught.value.key == key
    assert message in caught.value.message


def test_an_ambiguous_study_is_refused_by_the_cli_in_one_line(tmp_path):
    path = study(tmp_path, arch("resnet", "resnet"), arch("resnet-b", "resnet", width=6))
    done = run_mc("status", path, "--results", tmp_path / "results")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr
    assert re.search(r'report\.subject: ambiguous: .*\[report\] subject = "resnet"$', lines[0])
    assert not (tmp_path / "results").exists()


def test_a_swept_gamma_that_changes_a_default_is_refused(tmp_path):
    path = study(tmp_path, arch("resnet", "resnet"), arch("fc", "fully-connected"))
    path.write_text(path.read_text().replace("gamma = 1.0\n", "") +
                    "\n[sweep]\ngamma = [1.0, 0.0]\n")
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert caught.value.key == "report.subject"
    assert "differs between grid points" in caught.value.message
