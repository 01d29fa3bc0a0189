"""Every claim of every committed report (``results/*/report/claims.json``) holds against
that report's own CSV files, re-derived independently (:mod:`claims_naive`); its text is the
one renderer's of its record, and ``index.md`` says exactly those sentences."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from resnet_mc.pipeline.report.claims import from_record, render
from tests.pipeline.report.claims_naive import problems

ROOT = Path(__file__).resolve().parents[3]
COMMITTED = sorted((ROOT / "results").glob("*/report/claims.json"))


def test_the_shipped_reports_have_their_claims():
    assert ROOT / "results" / "paper-table1" / "report" / "claims.json" in COMMITTED


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: p.parent.parent.name)
def test_every_committed_claim_holds(path):
    assert problems(path.parent) == []
    index = (path.parent / "index.md").read_text(encoding="utf-8")
    for record in json.loads(path.read_text(encoding="utf-8")):
        assert record["id"].startswith(f"{path.parent.parent.name}/")
        assert f"- {record['text']}" in index, record["id"]


def _with(kind: str) -> Path:
    """The first committed report with a claim of ``kind`` (else the first)."""
    return next((p for p in COMMITTED if any(r["kind"] == kind for r in json.loads(
        p.read_text(encoding="utf-8")))), COMMITTED[0])


@pytest.mark.parametrize("corrupt", ["value", "direction", "subject_value", "bound", "n"])
def test_a_corrupted_committed_claim_is_found(corrupt, tmp_path):
    kind = {"bound": "bound", "n": "median-decrease"}.get(corrupt, "decrease")
    copy = tmp_path / "report"
    shutil.copytree(_with(kind).parent, copy)
    records = json.loads((copy / "claims.json").read_text(encoding="utf-8"))
    target = next((r for r in records if r["kind"] == kind), None)
    if target is None:
        target = next(r for r in records if r["kind"] == "count")
        target["value"] = target["n"] + 1
    elif corrupt == "value":
        target["value"] = -target["value"]
    elif corrupt == "direction":
        target["direction"] = {"lower": "higher"}.get(target["direction"], "lower")
    elif corrupt == "subject_value":
        target["subject_value"] *= 1 + 1e-6
    elif corrupt == "bound":
        target["value"] = round(target["subject_value"], 3)  # "below 0.146" of 0.1461149
        target["value"] -= 1e-3 if target["value"] > target["subject_value"] else 0
        target["text"] = target["text"].replace(
            target["text"].split("stays below ")[1].split(" ")[0], f"{target['value']:.3f}")
    else:
        target["n"] += 1
    (copy / "claims.json").write_text(json.dumps(records), encoding="utf-8")
    assert any(target["id"] in p for p in problems(copy))


def test_a_corrupted_best_of_n_claim_is_found(tmp_path):
    """A best-of-N claim whose curve value is off, its text re-rendered to match: the checker
    re-derives it from best_of_n.csv and finds it."""
    copy = tmp_path / "report"
    shutil.copytree(_with("best-of-n").parent, copy)
    records = json.loads((copy / "claims.json").read_text(encoding="utf-8"))
    target = next(r for r in records if r["kind"] == "best-of-n" and r["counts"] is None)
    target["extra"]["at"][-1][2] *= 1 + 1e-6
    target["text"] = render(from_record(target))
    (copy / "claims.json").write_text(json.dumps(records), encoding="utf-8")
    assert any(target["id"] in p and "best_of_n.csv" in p for p in problems(copy))
