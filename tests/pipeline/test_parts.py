"""``mc run --part K/N``: parts of one study at once on one folder, as a Slurm array runs them.

Every test runs real ``mc`` processes on the tiny study (18 runs: 3 architectures × 6 seeds)
and compares the rows read back with those of one plain ``mc run`` of it, exactly. A part
is stopped at a chosen moment by a small wrapper of ``mc`` (:data:`PAUSING_MC`, written to
the test's folder): it sends itself SIGSTOP just before or just after renaming its K-th batch
file into place, so that "a part still running, mid-way" is a fact, not a race; it is killed
(SIGKILL, by itself) inside its K-th batch file with the suite's ``faulty_mc.py``.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from resnet_mc.pipeline import part_runner, storage
from resnet_mc.pipeline.storage import ResultsDir
from resnet_mc.pipeline.study import load_study

from .conftest import TINY_STUDY, rows, run_mc

FAULTY_MC = Path(__file__).with_name("faulty_mc.py")
RUN = ("--jobs", "1", "--batch-size", "1", "--quiet")
TOTAL = 18

#: ``mc`` that stops itself (SIGSTOP) at its MC_PAUSE_AT-th batch file, MC_PAUSE_WHEN
#: ``before`` (complete in its temporary file) or ``after`` it is renamed into place.
PAUSING_MC = """\
import os, signal, sys
k, when, count = int(os.environ["MC_PAUSE_AT"]), os.environ["MC_PAUSE_WHEN"], [0]
replace = os.replace
def pausing(src, dst, **kwargs):
    if not str(dst).endswith(".parquet"):
        return replace(src, dst, **kwargs)
    count[0] += 1
    if when == "before" and count[0] == k:
        os.kill(os.getpid(), signal.SIGSTOP)
    replace(src, dst, **kwargs)
    if when == "after" and count[0] == k:
        os.kill(os.getpid(), signal.SIGSTOP)
os.replace = pausing
from resnet_mc.pipeline.cli import app
app(sys.argv[1:], prog_name="mc")
"""


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "COLUMNS": "200", **extra}


def start_part(study: Path, results: Path, part: str, *extra: str, script: Path | None = None,
               env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    command = [sys.executable, str(script)] if script else [str(Path(sys.executable).parent
                                                                / "mc")]
    return subprocess.Popen([*command, "run", str(study), "--results", str(results), "--part",
                             part, *RUN, *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env or _env())


def finish(proc: subprocess.Popen[str]) -> subprocess.CompletedProcess[str]:
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def paused(tmp_path: Path, study: Path, results: Path, part: str, at: int,
           when: str) -> subprocess.Popen[str]:
    """A part started and stopped (SIGSTOP) at its ``at``-th batch file."""
    script = tmp_path / "pausing_mc.py"
    script.write_text(PAUSING_MC)
    proc = start_part(study, results, part, script=script,
                      env=_env(MC_PAUSE_AT=str(at), MC_PAUSE_WHEN=when))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        pid, status = os.waitpid(proc.pid, os.WUNTRACED | os.WNOHANG)
        if pid and os.WIFSTOPPED(status):
            return proc
        assert not pid, f"part {part} ended before it paused: {proc.stderr.read()}"
        time.sleep(0.02)
    proc.kill()
    pytest.fail(f"part {part} did not pause")


def resume(proc: subprocess.Popen[str]) -> subprocess.CompletedProcess[str]:
    os.kill(proc.pid, signal.SIGCONT)
    return finish(proc)


def stored(results: Path) -> pd.DataFrame:
    """Stored rows without their provenance (version, time of writing)."""
    return rows(results, "tiny").drop(columns=["version"])


def part_files(results: Path) -> dict[str, list[str]]:
    """Batch file names of each part (``k2of4``), and ``""`` for untagged (compacted) ones."""
    files: dict[str, list[str]] = {}
    for path in sorted((results / "tiny" / "runs").rglob("*.parquet")):
        part = storage.tag_of(path)
        files.setdefault("" if part is None else part.tag, []).append(path.name)
    return files


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    """The tiny study's file, and its rows from one plain mc run."""
    folder = tmp_path_factory.mktemp("parts")
    study = folder / "tiny.toml"
    study.write_text(TINY_STUDY)
    done = run_mc("run", study, "--results", folder / "results", "--jobs", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    return study, stored(folder / "results")


def check_complete(results: Path, expected: pd.DataFrame) -> None:
    """The same rows as one mc run, bit for bit, none twice; one compacted file per
    architecture is left, of no part, and no temporary file."""
    got = stored(results)
    assert not got.duplicated(["architecture", "plant_seed", "seed"]).any()
    pd.testing.assert_frame_equal(got, expected, check_exact=True)
    assert set(part_files(results)) == {""} and len(part_files(results)[""]) == 3
    assert not list((results / "tiny" / "runs").rglob(".*"))


def test_four_parts_at_once_store_the_rows_of_one_run(reference, tmp_path):
    study, expected = reference
    results = tmp_path / "results"
    procs = [start_part(study, results, f"{k}/4") for k in range(4)]
    done = [finish(p) for p in procs]
    for d in done:
        assert d.returncode == 0, d.stderr
        assert "Traceback" not in d.stderr
    assert sum(int(re.search(r"part \d/4: (\d+) runs", d.stdout)[1]) for d in done) == TOTAL
    # Compacted once, by the part that completed the study.
    assert sum("compacted 18 batch files (18 rows) into 3" in d.stdout for d in done) == 1
    assert sum("every run of the study is stored" in d.stdout for d in done) == 1
    check_complete(results, expected)
    status = run_mc("status", study, "--results", results)
    assert status.returncode == 0, status.stderr
    lines = [line for line in status.stdout.splitlines() if re.search(r"│ \d/4 ", line)]
    assert len(lines) == 4, status.stdout
    for line in lines:
        cells = [c.strip() for c in line.strip("│ ").split("│")]
        assert cells[2] == "0" and cells[4] == "free", status.stdout  # missing, lock
    assert "still running" not in status.stdout


def test_two_parts_killed_mid_way_and_started_again_lose_and_double_nothing(reference,
                                                                           tmp_path):
    study, expected = reference
    results = tmp_path / "results"
    env = {1: _env(MC_FAULT="kill-parent@write#2"), 3: _env(MC_FAULT="kill-parent@renamed#3")}
    procs = [start_part(study, results, f"{k}/4", script=FAULTY_MC if k in env else None,
                        env=env.get(k)) for k in range(4)]
    done = [finish(p) for p in procs]
    assert [d.returncode for d in done] == [0, -signal.SIGKILL, 0, -signal.SIGKILL], \
        [d.stderr for d in done]
    files = part_files(results)
    assert len(files["k1of4"]) == 1 and len(files["k3of4"]) == 3  # written before the kills
    assert len(list((results / "tiny" / "runs").rglob(".*.tmp"))) == 1  # part 1's half file
    status = run_mc("status", study, "--results", results).stdout
    for k, missing, total in ((1, 3, 4), (3, 2, 5)):
        assert re.search(rf"│ {k}/4 +│ +{total - missing} │ +{missing} │ +{total} │ free: "
                         rf"killed \(pid {procs[k].pid} on ", status), status
    note = part_runner.missing_parts_note(load_study(study), ResultsDir.of(results, "tiny"))
    assert note is not None and note.startswith("tiny is incomplete: parts 1/4 (3 of 4 runs), "
                                                "3/4 (2 of 5 runs) have runs missing"), note
    again = [finish(start_part(study, results, f"{k}/4")) for k in (1, 3)]
    for d, k, runs, tmp in zip(again, (1, 3), (3, 2), (1, 0), strict=True):
        assert d.returncode == 0, d.stderr
        assert f"note: the last process of part {k}/4 (pid " in d.stderr
        assert ("1 unfinished temporary file(s) were removed" in d.stderr) == bool(tmp)
        assert f"tiny part {k}/4: {runs} runs" in d.stdout
    check_complete(results, expected)


def test_a_running_part_refuses_its_twin_other_splits_a_changed_study_and_plain_run(
        reference, tmp_path):
    study, expected = reference
    results = tmp_path / "results"
    holder = paused(tmp_path, study, results, "0/4", at=1, when="after")
    try:
        changed = tmp_path / "changed" / "tiny.toml"
        changed.parent.mkdir()
        changed.write_text(TINY_STUDY.replace("t_final = 0.3", "t_final = 0.2"))
        twin, other_split, changed_part, plain, bad = (finish(p) for p in [
            start_part(study, results, "0/4"), start_part(study, results, "1/2"),
            start_part(changed, results, "1/4"),
            subprocess.Popen([str(Path(sys.executable).parent / "mc"), "run", str(study),
                              "--results", str(results), *RUN], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=_env()),
            start_part(study, results, "4/4")])
        for refused in (twin, other_split, changed_part, plain, bad):
            assert refused.returncode == 2, refused.stderr
            assert "Traceback" not in refused.stderr
            # One line, but the changed study's, which lists each changed setting.
            assert len(refused.stderr.strip().splitlines()) == 1 or refused is changed_part
        assert re.match(rf"error: part 0/4 of this study is already running \(pid {holder.pid} "
                        r"on \S+, started \d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ\)", twin.stderr), \
            twin.stderr
        assert f"error: part 0/4 of this study is running (pid {holder.pid} on" in \
            other_split.stderr and "run --part K/4 until they end" in other_split.stderr
        assert "differs from the study whose runs are stored" in changed_part.stderr
        assert "t_final" in changed_part.stderr
        assert plain.stderr.startswith("error: parts of this study are running on ")
        assert f"part 0/4 (pid {holder.pid} on" in plain.stderr
        assert bad.stderr.startswith("error: --part '4/4': expected K/N with 0 <= K < N")
        assert part_files(results) == {"k0of4": part_files(results)["k0of4"]}
        assert len(part_files(results)["k0of4"]) == 1  # nothing of the refused ones
        status = run_mc("status", study, "--results", results).stdout
        assert re.search(rf"│ 0/4 +│ +1 │ +3 │ +4 │ running: pid {holder.pid} on ", status), \
            status
        assert "tiny is still running: parts 0/4 are writing to" in status
    finally:
        holder.kill()
        holder.communicate()


def test_a_compaction_beside_two_running_parts_loses_and_doubles_nothing(reference, tmp_path):
    study, expected = reference
    results = tmp_path / "results"
    # Part 1 stops with its 2nd batch complete in its temporary file, part 3 with its 2nd
    # renamed into place: both still running, mid-way, holding their locks.
    one = paused(tmp_path, study, results, "1/4", at=2, when="before")
    three = paused(tmp_path, study, results, "3/4", at=2, when="after")
    try:
        others = [finish(start_part(study, results, f"{k}/4")) for k in (0, 2)]
        assert [d.returncode for d in others] == [0, 0], [d.stderr for d in others]
        running = part_files(results)
        assert len(running["k1of4"]) == 1 and len(running["k3of4"]) == 2
        temporary = list((results / "tiny" / "runs").rglob(".*-k1of4.tmp"))
        assert len(temporary) == 1
        compact = run_mc("compact", study, "--results", results)
        assert compact.returncode == 0, compact.stderr
        assert ("compacted 9 batch files (9 rows) into 3; left the 3 batch file(s) of the "
                "parts still running (1/4, 3/4) as they are") in compact.stdout, compact.stdout
        after = part_files(results)
        assert after["k1of4"] == running["k1of4"] and after["k3of4"] == running["k3of4"]
        assert temporary[0].exists()  # the running part's batch being written
        assert len(stored(results)) == 9 + 3
    finally:
        ended = [resume(one), resume(three)]
    assert [d.returncode for d in ended] == [0, 0], [d.stderr for d in ended]
    assert sum("compacted" in d.stdout for d in ended) == 1  # the last part compacts the rest
    check_complete(results, expected)


def test_part_lock_holder_names_pid_host_start(tmp_path):
    """The lock file of a part names its holder; a free one whose file still names it was
    killed (what mc status prints)."""
    folder = ResultsDir(tmp_path / "tiny")
    part = storage.Part(2, 4)
    with storage.step_lock(folder), storage.part_lock(folder, part, "abc") as held:
        assert held.previous is None
        (state,) = storage.part_states(folder)
        assert state.running and state.holder.pid == os.getpid() and state.holder.study == "abc"
    (state,) = storage.part_states(folder)
    assert not state.running and not state.killed  # ended: its file emptied


def test_a_part_beside_a_plain_run_or_with_seeds_is_refused(reference, tmp_path):
    study, _ = reference
    results = tmp_path / "results"
    folder = ResultsDir.of(results, "tiny")
    with storage.lock(folder):  # what a plain mc run holds for its whole run
        beside = run_mc("run", study, "--results", results, "--part", "0/2", *RUN)
    assert beside.returncode == 2, beside.stderr
    assert beside.stderr.startswith(f"error: another mc run (pid {os.getpid()}) is writing to "
                                    f"{folder.root}, running the whole study"), beside.stderr
    seeds = run_mc("run", study, "--results", results, "--part", "0/2", "--seeds", "0:3")
    assert seeds.returncode == 2
    assert seeds.stderr.strip() == ("error: --part 0/2 runs its share of every run of the "
                                    "study; it cannot be combined with --seeds: use one or "
                                    "the other")
    assert not folder.runs.exists()
