"""Who writes a results folder: the study lock, the parts' locks, the step lock.

Each lock is an ``fcntl.flock`` on a file of the study's folder, freed by the system when
its holder dies, however it dies:

- ``.lock``, the *study lock*: held exclusively by a plain ``mc run`` for its whole run
  (its process id in the file, :func:`lock`); shared by every ``mc run --part K/N`` for its
  whole run and by ``mc compact`` (:func:`shared_lock`). So a plain run and anything else
  exclude each other, while parts run beside parts and beside a compaction.
- ``.parts/K-of-N.lock``, a *part lock* (:func:`part_lock`): held by the one process that
  runs part K of N, which writes its :class:`Holder` into it (process id, host, start time,
  study hash). A second process of the same part is refused, naming it. The file is emptied
  when the part ends, so a file that names a holder whose lock is free was left by a part
  that was killed (:attr:`PartLock.previous`).
- ``.parts/steps.lock``, the *step lock* (:func:`step_lock`): held for the short steps that
  must not interleave: a part's start (the guards, its part lock, the manifest), a part's
  end (is it the last? then the study's compaction), and ``mc compact``.

A part's batch files and temporary files carry its tag (``-k2of4`` before the suffix,
:func:`tag_of`), so that a compaction leaves a running part's files alone and a restarted
part removes only its own unfinished temporary files.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO

from resnet_mc.pipeline.storage.provenance import now_utc
from resnet_mc.pipeline.storage.schema import ResultsDir, StorageError

#: How long a second ``mc run`` tries for the lock before it is refused: a reader asking
#: whether a writer runs (:func:`running_writer`) holds the lock for an instant.
LOCK_PATIENCE_S = 1.0

#: How long a part or ``mc compact`` waits for the step lock (held for milliseconds by a
#: part's start or end, for the seconds of a compaction by the part that completes a study).
STEP_PATIENCE_S = 600.0


@dataclass(frozen=True, order=True)
class Part:
    """Part ``k`` of ``n`` (``0 <= k < n``) of a study's runs (:mod:`resnet_mc.pipeline.parts`)."""

    k: int
    n: int

    @classmethod
    def parse(cls, text: str) -> Part:
        """``K/N`` as ``--part`` takes it; ValueError with the one line to print."""
        match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
        if match is None or not int(match[1]) < int(match[2]):
            raise ValueError(f"--part {text!r}: expected K/N with 0 <= K < N (part K of N, "
                             "numbered from 0, as $SLURM_ARRAY_TASK_ID of --array=0-15 "
                             "with N = 16), e.g. --part 0/16")
        return cls(int(match[1]), int(match[2]))

    @property
    def tag(self) -> str:
        """What its files' names carry: ``k2of4``."""
        return f"k{self.k}of{self.n}"

    def __str__(self) -> str:
        return f"{self.k}/{self.n}"


_TAGGED = re.compile(r"-k(\d+)of(\d+)\.(?:parquet|tmp)$")
_LOCK_NAME = re.compile(r"(\d+)-of-(\d+)\.lock")


def tag_of(path: Path) -> Part | None:
    """The part whose batch (or temporary) file ``path`` is, or ``None`` (a plain run's, a
    compacted file)."""
    match = _TAGGED.search(path.name)
    return None if match is None else Part(int(match[1]), int(match[2]))


@dataclass(frozen=True)
class Holder:
    """The process that holds (or, killed, held) a part lock or the step lock."""

    pid: int
    host: str
    started: str
    #: The hash of the study it runs.
    study: str = ""

    @classmethod
    def me(cls, study: str = "") -> Holder:
        return cls(os.getpid(), socket.gethostname(),
                   now_utc().strftime("%Y-%m-%dT%H:%M:%SZ"), study)

    @classmethod
    def parse(cls, text: str) -> Holder | None:
        try:
            fields = json.loads(text)
            return cls(int(fields["pid"]), str(fields["host"]), str(fields["started"]),
                       str(fields.get("study", "")))
        except (ValueError, KeyError, TypeError):
            return None

    def __str__(self) -> str:
        return f"pid {self.pid} on {self.host}, started {self.started}"


@dataclass(frozen=True)
class Writer:
    """The ``mc run`` that holds a results folder's lock."""

    #: Its process id; ``None`` in the instant before it has written it.
    pid: int | None

    def __str__(self) -> str:
        return "pid unknown" if self.pid is None else f"pid {self.pid}"


def parts_folder(results: ResultsDir) -> Path:
    return results.root / ".parts"


def part_lock_file(results: ResultsDir, part: Part) -> Path:
    return parts_folder(results) / f"{part.k}-of-{part.n}.lock"


@contextmanager
def lock(results: ResultsDir) -> Iterator[None]:
    """Hold the study lock exclusively, so that two ``mc run`` never write the same study.

    The lock file holds the holder's process id while it is held.

    Raises
    ------
    StorageError
        Another process holds it (a plain ``mc run``: its process id; parts or
        ``mc compact``: each running part).
    """
    results.root.mkdir(parents=True, exist_ok=True)
    # Opened without truncating: the process id in it is the holder's, until we hold it.
    with open(results.lock_file, "a+") as handle:
        deadline = time.monotonic() + LOCK_PATIENCE_S
        while not _try_lock(handle, fcntl.LOCK_EX):
            if time.monotonic() >= deadline:
                raise StorageError(_held_message(results, handle))
            time.sleep(0.05)
        handle.truncate(0)
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        try:
            yield
        finally:
            handle.truncate(0)
            fcntl.flock(handle, fcntl.LOCK_UN)


def _held_message(results: ResultsDir, handle: IO[str]) -> str:
    parts = running_parts(results)
    if parts:
        listed = "; ".join(f"part {part} ({holder or 'starting'})"
                           for part, holder in sorted(parts.items()))
        return (f"parts of this study are running on {results.root} ({listed}); mc run without "
                "--part would run their runs too, so it is refused: wait for them to end, or "
                "run the parts still missing with --part K/N (mc status lists them)")
    pid = _pid(handle)
    if pid is None:  # shared: mc compact (or a part in the instant before its part lock)
        return (f"mc compact (or an mc run --part starting) is using {results.root}; wait for "
                "it to finish and run again")
    return (f"another mc run ({Writer(pid)}) is writing to {results.root}; wait for it to "
            "finish (or stop it) and run again")


@contextmanager
def shared_lock(results: ResultsDir) -> Iterator[None]:
    """Hold the study lock shared (a part, ``mc compact``): refused, naming it, while a plain
    ``mc run`` holds it; writes nothing into the lock file."""
    results.root.mkdir(parents=True, exist_ok=True)
    with open(results.lock_file, "a+") as handle:
        deadline = time.monotonic() + LOCK_PATIENCE_S
        while not _try_lock(handle, fcntl.LOCK_SH):
            if time.monotonic() >= deadline:
                raise StorageError(f"another mc run ({Writer(_pid(handle))}) is writing to "
                                   f"{results.root}, running the whole study; wait for it to "
                                   "finish (or stop it) and run again")
            time.sleep(0.05)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextmanager
def step_lock(results: ResultsDir, patience_s: float | None = None) -> Iterator[None]:
    """Hold the step lock (waiting up to :data:`STEP_PATIENCE_S` for it)."""
    folder = parts_folder(results)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "steps.lock", "a+") as handle:
        patience = STEP_PATIENCE_S if patience_s is None else patience_s
        deadline = time.monotonic() + patience
        while not _try_lock(handle, fcntl.LOCK_EX):
            if time.monotonic() >= deadline:
                handle.seek(0)
                holder = Holder.parse(handle.read())
                raise StorageError(f"{folder / 'steps.lock'} has been held for more than "
                                   f"{patience:.0f} s ({holder or 'holder unknown'}), by a "
                                   "compaction or a part starting or ending; run again later")
            time.sleep(0.02)
        _write(handle, Holder.me())
        try:
            yield
        finally:
            handle.truncate(0)
            fcntl.flock(handle, fcntl.LOCK_UN)


class PartLock:
    """A held part lock (:func:`part_lock`); :meth:`release` lets it go (once)."""

    def __init__(self, handle: IO[str], previous: Holder | None) -> None:
        self.handle: IO[str] | None = handle
        #: The holder a killed process of this part left in the file (none if it ended).
        self.previous = previous

    def release(self) -> None:
        if self.handle is None:
            return
        self.handle.truncate(0)  # ended, not killed
        self.handle.flush()
        fcntl.flock(self.handle, fcntl.LOCK_UN)
        self.handle.close()
        self.handle = None


@contextmanager
def part_lock(results: ResultsDir, part: Part, study: str) -> Iterator[PartLock]:
    """Hold the lock of ``part`` (call under :func:`step_lock`), with this process as its
    :class:`Holder`; let go at the end (or before, :meth:`PartLock.release`).

    Raises
    ------
    StorageError
        Another process holds it; the message names it (pid, host, start).
    """
    path = part_lock_file(results, part)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle = open(path, "a+")  # noqa: SIM115 - PartLock closes it
    try:
        if not _try_lock(handle, fcntl.LOCK_EX):
            handle.seek(0)
            holder = Holder.parse(handle.read())
            raise StorageError(f"part {part} of this study is already running "
                               f"({holder or 'holder unknown'}), writing to {results.root}; "
                               "one process per part: wait for it to end (or stop it)")
        handle.seek(0)
        previous = Holder.parse(handle.read())
        _write(handle, Holder.me(study))
    except BaseException:
        handle.close()
        raise
    held = PartLock(handle, previous)
    try:
        yield held
    finally:
        held.release()


@dataclass(frozen=True)
class PartState:
    """A part lock file of the folder: who holds it now, or who held it when killed."""

    part: Part
    holder: Holder | None
    running: bool

    @property
    def killed(self) -> bool:
        return not self.running and self.holder is not None


def part_states(results: ResultsDir) -> list[PartState]:
    """Every part lock file of the folder, by part; changes nothing."""
    folder = parts_folder(results)
    if not folder.is_dir():
        return []
    states = []
    for path in folder.iterdir():
        match = _LOCK_NAME.fullmatch(path.name)
        if match is None:
            continue
        try:
            handle = open(path)
        except FileNotFoundError:
            continue
        with handle:
            running = not _try_lock(handle, fcntl.LOCK_SH)
            if not running:
                fcntl.flock(handle, fcntl.LOCK_UN)
            holder = Holder.parse(handle.read())
        states.append(PartState(Part(int(match[1]), int(match[2])), holder, running))
    return sorted(states, key=lambda s: (s.part.n, s.part.k))


def running_parts(results: ResultsDir) -> dict[Part, Holder | None]:
    """The parts running now and their holders (``None`` in the instant before one wrote)."""
    return {s.part: s.holder for s in part_states(results) if s.running}


def check_parts(results: ResultsDir, part: Part, study: str) -> None:
    """Refuse ``part`` of the study of hash ``study`` beside running parts of another split
    or of another version of the study (call under :func:`step_lock`): their runs overlap."""
    for other, holder in sorted(running_parts(results).items()):
        if other.n != part.n:
            raise StorageError(f"part {other} of this study is running ({holder}) on "
                               f"{results.root}; parts of {other.n} and of {part.n} would "
                               f"run some runs twice: run --part K/{other.n} until they end")
        if holder is not None and holder.study and holder.study != study:
            raise StorageError(f"part {other} ({holder}) runs another version of the study "
                               f"(hash {holder.study}, {study} now) on {results.root}; the "
                               "parts of one folder must run the same study: wait for it to "
                               "end")


def running_writer(results: ResultsDir) -> Writer | None:
    """The plain ``mc run`` writing to ``results`` now, or ``None``; creates and changes
    nothing. (Parts hold the study lock shared: :func:`running_parts` names them.)"""
    try:
        handle = open(results.lock_file)
    except FileNotFoundError:
        return None
    with handle:
        # Shared, so that two readers never block each other; a writer starting meanwhile
        # retries (LOCK_PATIENCE_S).
        if not _try_lock(handle, fcntl.LOCK_SH):
            return Writer(_pid(handle))
        fcntl.flock(handle, fcntl.LOCK_UN)
    return None


def stale_writer(results: ResultsDir) -> int | None:
    """The process id of an earlier ``mc run`` that died holding the folder's lock.

    :func:`lock` empties the lock file before it lets go, so a free lock whose file
    still holds a process id was held by a process that was killed.
    """
    if running_writer(results) is not None:
        return None  # a live writer: storage.lock refuses this run
    try:
        text = results.lock_file.read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    return int(text) if text.isdecimal() else None


def _write(handle: IO[str], holder: Holder) -> None:
    handle.truncate(0)
    handle.write(json.dumps(asdict(holder)) + "\n")
    handle.flush()


def _try_lock(handle: IO[str], mode: int) -> bool:
    try:
        fcntl.flock(handle, mode | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _pid(handle: IO[str]) -> int | None:
    handle.seek(0)
    text = handle.read().strip()
    return int(text) if text.isdigit() else None
