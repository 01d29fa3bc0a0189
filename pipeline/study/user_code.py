"""A user's Python module named by a study file: its text, and its function compiled by Numba.

A study may name a plant's drift ``drift(x, params)`` (or ``drift(x, t, params)``) or a
reference ``xd(t)`` in a Python module beside it (``module = "plants/lorenz.py"``,
``function = "drift"``), written in plain numpy. :func:`read_module` reads its text when the
study is loaded: the text is part of the study's hash, so a changed module is a changed
study (and the results folder's guard refuses it). :class:`UserFunction` holds the text, not
the function, so it travels to any worker as plain data; :meth:`UserFunction.compiled`
executes the text and compiles the function with Numba once per process (every plain
function of the module is compiled with it, so that the named one may call helpers defined
beside it); :func:`parameters` makes a plant's ``params`` the named tuple its drift reads
(``params.rho``).

Errors are :class:`UserCodeError`, one line that names the file and the line: the module
cannot be read, imports a module or reads a file that its hash would not see (the hash is
the module's text alone: only numpy and math may be imported), does not run, has no such
function, or Numba cannot compile it (Numba's own message, its file and line).
"""

from __future__ import annotations

import collections
import functools
import hashlib
import linecache
import re
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from resnet_mc.pipeline.study.user_source import foreign_code


class UserCodeError(ValueError):
    """A user's module that cannot be used; ``str()`` is one line naming the file and line."""


@dataclass(frozen=True)
class UserFunction:
    """Function ``function`` of the Python module at ``path`` (as the study file names it).

    Attributes
    ----------
    path : str
        The module as written in the study file (relative to the study file's folder).
    resolved : str
        Its absolute path when the study was loaded (for messages and Numba's line numbers).
    function : str
        The function's name.
    source : str
        The module's text when the study was loaded.
    """

    path: str
    resolved: str
    function: str
    source: str = field(repr=False)

    @property
    def sha256(self) -> str:
        """SHA-256 of the module's text (UTF-8), part of the study's hash."""
        return hashlib.sha256(self.source.encode()).hexdigest()

    def compiled(self) -> Any:
        """The function compiled by Numba (``numba.njit``), once per process and text."""
        key = (self.resolved, self.function, self.sha256)
        if key not in _COMPILED:
            _COMPILED[key] = _compile(self)
        return _COMPILED[key]

    def takes_time(self) -> bool:
        """Whether the function takes ``(x, t, params)``, not ``(x, params)``: a
        time-varying plant (:func:`~resnet_mc.kernels.user_plant.takes_time`)."""
        import inspect

        return len(inspect.signature(self.compiled().py_func).parameters) == 3

    def call(self, *args: Any) -> Any:
        """Call the compiled function; Numba's compile errors become :class:`UserCodeError`."""
        import numba

        function = self.compiled()
        try:
            return function(*args)
        except numba.core.errors.NumbaError as exc:
            raise UserCodeError(_numba_message(self, exc)) from None


_COMPILED: dict[tuple[str, str, str], Any] = {}


def parameters(params: tuple[tuple[str, float], ...]) -> tuple:
    """A plant's ``params`` as the named tuple its drift receives (``params.rho``).

    One class per set of names and process, so that Numba compiles the drift once for it.
    """
    return _parameter_class(tuple(name for name, _ in params))(*(v for _, v in params))


@functools.cache
def _parameter_class(names: tuple[str, ...]) -> type:
    return collections.namedtuple("Params", names)


def read_module(base: Path, path: str, function: str) -> UserFunction:
    """The :class:`UserFunction` ``function`` of module ``path`` (relative to ``base``).

    Raises
    ------
    UserCodeError
        No such file, not readable as UTF-8 text, not a ``.py`` file, or a module that
        imports other modules than numpy and math or reads a file
        (:func:`~.user_source.foreign_code`: the study's hash would not see them).
    """
    file = (base / path).resolve()
    if file.suffix != ".py":
        raise UserCodeError(f"{path} is not a Python module (a .py file)")
    try:
        source = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserCodeError(f"no such module: {base / path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserCodeError(f"cannot read {base / path} ({exc})") from None
    foreign = foreign_code(source)
    if foreign is not None:
        line, what = foreign
        raise UserCodeError(f"{path}, line {line}: the module {what}; a plant or reference "
                            f"module may import only numpy and math and read no file, since "
                            f"the study's hash covers this file's text alone (a change "
                            f"elsewhere would go unseen): put what it needs in {path} itself")
    return UserFunction(path=path, resolved=str(file), function=function, source=source)


def _compile(user: UserFunction) -> Any:
    """Execute the module's text and return its function ``user.function``, jitted."""
    import numba

    name = f"resnet_mc_user_{user.sha256[:16]}"
    module = types.ModuleType(name)
    module.__file__ = user.resolved
    # Numba and tracebacks read source lines through linecache: the text loaded, not the file
    lines = user.source.splitlines(keepends=True)
    linecache.cache[user.resolved] = (len(user.source), None, lines, user.resolved)
    try:
        code = compile(user.source, user.resolved, "exec")
        exec(code, module.__dict__)  # noqa: S102 - the user's own module, named in their study
    except SyntaxError as exc:
        raise UserCodeError(f"{user.path}, line {exc.lineno}: {exc.msg}") from None
    except Exception as exc:  # noqa: BLE001 - any error of the module's top level
        raise UserCodeError(f"{user.path}{_line_of(exc, user.resolved)}: running the module "
                            f"raised {type(exc).__name__}: {exc}") from None
    found = module.__dict__.get(user.function)
    if not isinstance(found, types.FunctionType):
        functions = sorted(k for k, v in module.__dict__.items()
                           if isinstance(v, types.FunctionType) and not k.startswith("_"))
        raise UserCodeError(f"{user.path} has no function {user.function!r} (it defines "
                            f"{', '.join(functions) or 'no functions'})")
    options = {"cache": False, "fastmath": False, "error_model": "numpy", "nogil": True}
    for key, value in list(module.__dict__.items()):  # its helpers too, defined here
        if isinstance(value, types.FunctionType) and value.__code__.co_filename == user.resolved:
            module.__dict__[key] = numba.njit(**options)(value)
    return module.__dict__[user.function]


def _line_of(exc: BaseException, filename: str) -> str:
    """``", line N"`` of the innermost frame of ``exc`` in ``filename`` ("" if none)."""
    line = None
    tb = exc.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == filename:
            line = tb.tb_lineno
        tb = tb.tb_next
    return "" if line is None else f", line {line}"


def _numba_message(user: UserFunction, exc: Exception) -> str:
    """Numba's compile error as one line: what it says, and the file and line it names."""
    text = str(exc)
    where = re.findall(r'File "([^"]+)", line (\d+)', text)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    skip = ("Failed in ", "During:", "File ", "<source", "^", "- ", "Resolution failure",
            "There are ", "No implementation", "This error")
    what = next((line for line in lines if not line.startswith(skip)
                 and not line.startswith(("def ", "return ", "    "))), lines[0] if lines else "")
    mine = [(file, line) for file, line in where if _same_file(file, user.resolved)]
    file, line = (mine or where or [(user.resolved, "?")])[-1]
    shown = user.path if _same_file(file, user.resolved) else file
    return (f"Numba cannot compile {user.function}() of {user.path}: {what} "
            f"({shown}, line {line})")


def _same_file(named: str, resolved: str) -> bool:
    """Whether Numba's ``named`` (relative to the working folder, or absolute) is ``resolved``."""
    try:
        return Path(named).resolve() == Path(resolved)
    except OSError:
        return False
