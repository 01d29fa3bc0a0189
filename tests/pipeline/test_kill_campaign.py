"""Kill anywhere, lose nothing: a seeded campaign of SIGKILLs against the real ``mc run``.

Each attempt starts ``mc run`` (in a session of its own, so that its whole process group can
be killed) and sends one SIGKILL at a moment drawn from the campaign's seed: to the whole
process group, to the parent alone, to one loky worker (one lost while the pool starts may
be replaced: the run goes on, and is then killed whole), or to a helper process of the pool
(a resource tracker; the run goes on, and is then killed whole); during start-up, while the
workers compute, half-way through writing a batch file, or around its rename (those two from
inside the process, by ``faulty_mc.py``). Then ``mc run`` again, until the kills are spent,
and once more to the end. Every interrupted run ends with one clear line or (killed itself)
none, never a traceback; a run after a killed one says what it found; no process of a killed
run is left behind; and the final rows are, bit for bit, those of an uninterrupted run: none
missing, none twice, no temporary file left.

The seed is drawn afresh each time and printed with any failure; ``MC_KILL_SEED=<seed>``
replays a campaign (the kill moments, not the machine's timing).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pytest

from .conftest import mc_command, rows, run_mc

FAULTY_MC = Path(__file__).with_name("faulty_mc.py")
KILLS = 20

#: The paper's ResNet (whose batched kernel test_run's SLOW_STUDY compiles too) over 10 s:
#: a batch of 2 seeds takes 0.2-0.6 s, so kills land mid-batch; 32 batches of it, and 32
#: quick ones of "none" (it diverges at once), outlast 20 kills (which let 12-33 through).
CAMPAIGN_STUDY = """\
name = "campaign"

[plant]
seed = 0
n = 10

[simulation]
t_final = 10.0
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 64
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 10
width = 10

[[architecture]]
name = "none"
kind = "none"
"""
TOTAL = 128
RUN = ("--jobs", "2", "--batch-size", "2", "--quiet")

#: Who is killed, and when. The moments "write" and "rename" come from inside the parent, so
#: they go with the group or the parent alone.
TARGETS = ("group", "parent", "worker", "helper")
MOMENTS = {"group": ("start-up", "compute", "write", "rename"),
           "parent": ("start-up", "compute", "write", "rename"),
           "worker": ("start-up", "compute"), "helper": ("start-up", "compute")}


@dataclass
class Attempt:
    """One ``mc run`` of the campaign and what was done to it."""

    target: str
    moment: str
    kills: int = 0
    returncode: int | None = None
    stdout: str = ""
    stderr: str = ""
    expected_note: str | None = None
    events: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def __str__(self) -> str:
        return (f"{self.target}@{self.moment}: {'; '.join(self.events)} -> rc "
                f"{self.returncode} after {self.seconds:.1f} s; stderr {self.stderr.strip()!r}")


def session(sid: int) -> list[tuple[int, str]]:
    """The live processes of session ``sid``: (pid, command line)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdecimal():
            continue
        pid = int(entry)
        try:
            if os.getsid(pid) != sid or Path(f"/proc/{pid}/stat").read_text().split(
                    ")")[-1].split()[0] == "Z":
                continue
            command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError):  # gone meanwhile
            continue
        found.append((pid, command))
    return found


def role(command: str) -> str:
    if "resource_tracker" in command or "loky_tracker" in command:  # stdlib's, loky's
        return "helper"
    return "worker" if "popen_loky_posix" in command else "parent"


class Campaign:
    def __init__(self, study: Path, results: Path, seed: int) -> None:
        self.study, self.results, self.seed = study, results, seed
        self.rng = random.Random(seed)
        self.runs = results / "campaign" / "runs"
        self.log: list[Attempt] = []

    def fail(self, message: str) -> None:
        err = self.results.parent / "err.txt"
        if self.log and not self.log[-1].stderr and err.exists():
            self.log[-1].stderr = err.read_text()
        lines = "\n".join(f"  {i}. {a}" for i, a in enumerate(self.log, 1))
        pytest.fail(f"{message}\ncampaign seed {self.seed} (replay: MC_KILL_SEED={self.seed} "
                    f"pytest {__file__})\n{lines}", pytrace=False)

    def files(self) -> int:
        return len(list(self.runs.rglob("*.parquet"))) if self.runs.exists() else 0

    def attempt(self) -> Attempt:
        target = self.rng.choice(TARGETS)
        moment = self.rng.choice(MOMENTS[target])
        # Every draw made up front, the same ones each attempt, so that a seed replays the
        # campaign's moments whatever the machine's timing.
        draw = {"stage": self.rng.choice(["rename", "renamed"]), "k": self.rng.randint(1, 3),
                "files": self.rng.randint(1, 3), "after": self.rng.uniform(0.0, 0.2),
                "start-up": self.rng.uniform(0.0, 3.0), "found": self.rng.uniform(0.0, 0.3),
                "pick": self.rng.random(), "then": self.rng.randint(1, 2)}
        attempt = Attempt(target, moment, expected_note=self.expected_note())
        self.log.append(attempt)
        env = {**os.environ, "COLUMNS": "200"}
        command = [*mc_command(), "run", str(self.study), "--results", str(self.results), *RUN]
        if moment in ("write", "rename"):
            stage = "write" if moment == "write" else draw["stage"]
            env["MC_FAULT"] = f"kill-{target}@{stage}#{draw['k']}"
            command = [sys.executable, str(FAULTY_MC), *command[len(mc_command()):]]
            attempt.events.append(f"in-process SIGKILL of the {target} at batch "
                                  f"{draw['k']}'s {stage}")
            attempt.kills = 1
        out, err = self.results.parent / "out.txt", self.results.parent / "err.txt"
        began = time.monotonic()
        with open(out, "w") as stdout, open(err, "w") as stderr:
            process = subprocess.Popen(command, stdout=stdout, stderr=stderr, env=env,
                                       start_new_session=True)
        try:
            if moment not in ("write", "rename"):
                self.strike(process, attempt, draw)
            process.wait(timeout=180)
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        attempt.returncode = process.returncode
        self.wait_for_session_end(process.pid, attempt)
        attempt.seconds = time.monotonic() - began
        attempt.stdout, attempt.stderr = out.read_text(), err.read_text()
        return attempt

    def strike(self, process: subprocess.Popen, attempt: Attempt, draw: dict) -> None:
        """Kill ``attempt``'s target at its moment from outside (and the group after a helper)."""
        before = self.files()
        if attempt.moment == "compute":
            self.wait(process, lambda: self.files() >= before + draw["files"], attempt)
            time.sleep(draw["after"])
        elif attempt.target in ("group", "parent"):  # imports, lock, pool, kernels' cache
            time.sleep(draw["start-up"])
        if attempt.target == "group":
            self.kill(process, attempt, "the process group", process.pid, group=True)
        elif attempt.target == "parent":
            self.kill(process, attempt, "the parent", process.pid)
        else:
            live: list[int] = []

            def found() -> bool:
                live[:] = sorted(pid for pid, command in session(process.pid)
                                 if role(command) == attempt.target)
                return bool(live)

            self.wait(process, found, attempt)
            if attempt.moment == "start-up":
                time.sleep(draw["found"])
            chosen = live[int(draw["pick"] * len(live))]
            self.kill(process, attempt, f"a {attempt.target}", chosen)
        if attempt.target == "helper":
            # The run outlives a helper (it finishes, quietly); kill it whole a little later.
            now = self.files()
            self.wait(process, lambda: self.files() >= now + draw["then"], attempt)
            self.kill(process, attempt, "then the process group", process.pid, group=True)
        elif attempt.target == "worker" and attempt.moment == "start-up":
            # A worker lost before mc run took the pool is replaced, and the run goes on;
            # one lost after it ends the run (rc 1). Kill a run that went on, whole.
            now = self.files()
            deadline = time.monotonic() + 120
            while process.poll() is None and self.files() < now + draw["then"]:
                if time.monotonic() > deadline:
                    self.fail("no batch and no end within 120 s of a worker lost at start-up")
                time.sleep(0.005)
            if process.poll() is None:
                self.kill(process, attempt, "then the process group", process.pid, group=True)

    def wait(self, process: subprocess.Popen, ready, attempt: Attempt) -> None:
        deadline = time.monotonic() + 120
        while not ready():
            if process.poll() is not None:
                self.fail(f"mc run ended (rc {process.returncode}) before its kill "
                          f"({attempt.target}@{attempt.moment})")
            if time.monotonic() > deadline:
                self.fail(f"no moment for {attempt.target}@{attempt.moment} within 120 s")
            time.sleep(0.005)

    def kill(self, process: subprocess.Popen, attempt: Attempt, who: str, pid: int, *,
             group: bool = False) -> None:
        if process.poll() is not None:
            self.fail(f"mc run ended (rc {process.returncode}) before its kill of {who}")
        try:
            os.killpg(pid, signal.SIGKILL) if group else os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            self.fail(f"{who} (pid {pid}) was gone before its kill")
        attempt.kills += 1
        attempt.events.append(f"SIGKILL to {who} at {self.files()} files")

    def wait_for_session_end(self, sid: int, attempt: Attempt) -> None:
        """A killed run leaves nothing behind: its workers and helpers end within seconds."""
        deadline = time.monotonic() + 30
        while left := session(sid):
            if time.monotonic() > deadline:
                for pid, _ in left:
                    os.kill(pid, signal.SIGKILL)
                self.fail(f"processes of a killed mc run were left behind: {left}")
            time.sleep(0.05)

    def expected_note(self) -> str | None:
        """What the next run must say it found: the pid a killed run left in the lock."""
        lock = self.results / "campaign" / ".lock"
        pid = lock.read_text().strip() if lock.exists() else ""
        if not pid:
            return None
        leftovers = len(list(self.runs.rglob(".*.tmp")))
        files = f"; its {leftovers} unfinished temporary file(s) were removed" if leftovers \
            else ""
        return (f"note: the last mc run of this study (pid {pid}) ended without finishing (it "
                f"was killed){files}; every batch it wrote is kept, and this run runs the rest")

    def check(self, attempt: Attempt) -> None:
        """One clear line or none, never a traceback; the run after a kill says what it found."""
        lines = attempt.stderr.strip().splitlines()
        if any(word in attempt.stderr for word in ("Traceback", "KeyError", "Warning")):
            self.fail(f"a traceback or warning: {attempt.stderr}")
        if attempt.expected_note and lines and lines[0] != attempt.expected_note:
            self.fail(f"the run after a killed one said {lines[0]!r}, expected "
                      f"{attempt.expected_note!r}")
        notes = [line for line in lines if line.startswith("note: ")]
        others = [line for line in lines if not line.startswith("note: ")]
        if attempt.returncode == -signal.SIGKILL:
            if others:
                self.fail(f"a killed run printed {others}")
        elif attempt.target == "worker" and attempt.returncode == 1:
            if len(others) != 1 or not others[0].startswith(
                    "error: a worker process was lost under a batch (TerminatedWorkerError: "
                    "exit codes {SIGKILL(-9)}). Every batch written before is kept; run the "
                    "same command again to run the rest."):
                self.fail(f"a lost worker ended in {others}")
        else:
            self.fail(f"unexpected end: rc {attempt.returncode}")
        for note in notes:
            if note != attempt.expected_note and "resource tracker" not in note:
                self.fail(f"unexpected note {note!r}")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The campaign's study, run without interruption, in one process and full batches (a
    fifth of the time of the campaign's batches of 2 seeds, and the same bits)."""
    folder = tmp_path_factory.mktemp("campaign-reference")
    study = folder / "campaign.toml"
    study.write_text(CAMPAIGN_STUDY)
    done = run_mc("run", study, "--results", folder / "results", "--jobs", "1", "--quiet",
                  timeout=600)
    assert done.returncode == 0, done.stderr
    return study, rows(folder / "results", "campaign").drop(columns=["version"])


def test_kill_campaign_loses_and_doubles_nothing(reference, tmp_path):
    study, expected = reference
    seed = int(os.environ.get("MC_KILL_SEED") or random.SystemRandom().randrange(2**32))
    campaign = Campaign(study, tmp_path / "results", seed)
    kills = 0
    while kills < KILLS:
        attempt = campaign.attempt()
        kills += attempt.kills
        campaign.check(attempt)
    stored = campaign.files()
    final = run_mc("run", study, "--results", campaign.results, *RUN, timeout=600)
    if final.returncode != 0:
        campaign.fail(f"the last mc run failed: {final.stderr}")
    for line in final.stderr.strip().splitlines():
        if not line.startswith("note: "):
            campaign.fail(f"the last mc run said {line!r}")
    done = rows(campaign.results, "campaign").drop(columns=["version"])
    if len(done) != TOTAL or done.duplicated(["architecture", "seed"]).any():
        campaign.fail(f"{len(done)} rows stored of {TOTAL}")
    if list(campaign.results.rglob("*.tmp")):
        campaign.fail(f"temporary files left: {list(campaign.results.rglob('*.tmp'))}")
    if stored >= TOTAL // 2:
        campaign.fail(f"the study was complete before the campaign ended ({stored} files)")
    pd.testing.assert_frame_equal(done, expected, check_exact=True)
    print(f"kill campaign (seed {seed}): {kills} kills over {len(campaign.log)} runs, "
          f"{stored} of {TOTAL // 2} batch files written under them, {TOTAL} rows compared, "
          "0 lost, 0 doubled")
    for number, attempt in enumerate(campaign.log, 1):
        print(f"  {number}. {attempt}")


def test_a_killed_resource_tracker_costs_one_note_and_no_run(reference, tmp_path):
    """loky starts a new tracker; before, the new one printed a ``KeyError: '/loky-…'``
    traceback for each resource of the old one (see resnet_mc.pipeline.loky_tracker)."""
    study, expected = reference
    results = tmp_path / "results"
    err = tmp_path / "err.txt"
    with open(err, "w") as stderr:
        process = subprocess.Popen([*mc_command(), "run", str(study), "--results", str(results),
                                    "--seeds", "0:8", *RUN], stdout=subprocess.DEVNULL,
                                   stderr=stderr, start_new_session=True)
    campaign = Campaign(study, results, seed=0)
    attempt = Attempt("helper", "compute")
    campaign.wait(process, lambda: campaign.files() >= 1, attempt)
    tracker = [pid for pid, cmd in session(process.pid) if "loky_tracker" in cmd]
    assert len(tracker) == 1, session(process.pid)
    os.kill(tracker[0], signal.SIGKILL)
    assert process.wait(timeout=300) == 0, err.read_text()
    assert err.read_text().strip().splitlines() == [
        "note: a helper process of the worker pool (loky's resource tracker) was lost and "
        "replaced; no batch was affected"]
    done = rows(results, "campaign").drop(columns=["version"])
    pd.testing.assert_frame_equal(done, expected[expected["seed"] < 8].reset_index(drop=True),
                                  check_exact=True)
