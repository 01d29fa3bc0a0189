"""What a user's module says, read from its text without running it: imports and params read.

Two checks of a Python plant's or reference's module (:mod:`.user_code`), both on its syntax
tree:

- :func:`foreign_code`: the study's hash covers the module's text and nothing else, so the
  module may import only ``numpy`` (and its submodules), ``math`` and ``__future__``, and
  may not read files or run other code (``open``, ``exec``, ``eval``, ``__import__``,
  numpy's file readers). Anything else is a file or module the hash would not see: a change
  to it would leave the study's hash as it was and mix the runs of two plants in one
  results folder.
- :func:`parameters_read`: the keys of ``params`` that ``drift(x, params)`` reads, following
  ``params`` into the functions of the same module it is passed to. A key it never reads
  changes nothing, so :func:`~.plants.check_drift` refuses it. Where ``params`` is used in a
  way that does not say which key it reads, the answer is None: every key counts as read.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator

#: Modules a user's module may import (and their submodules, for numpy).
ALLOWED_MODULES = ("numpy", "math", "__future__")
#: Builtins that run other code or read files: the hash could not see what they reach.
_FOREIGN_CALLS = ("open", "exec", "eval", "__import__")
#: numpy's functions that read a file.
_NUMPY_READERS = ("load", "loadtxt", "genfromtxt", "fromfile", "fromregex", "memmap")
#: Attributes of a named tuple that are not a parameter (``params._asdict()``): all read.
_TUPLE_ATTRIBUTES = ("_asdict", "_fields", "_replace", "_make", "count", "index",
                     "_field_defaults")


def foreign_code(source: str) -> tuple[int, str] | None:
    """(line, what) of the first import or call the study's hash could not see, else None.

    ``what`` reads as the object of "the module …", e.g. ``imports helper`` or ``calls
    open()``. A module that is not valid Python gives None (compiling it says why).
    """
    tree = _parse(source)
    if tree is None:
        return None
    numpy_names: set[str] = set()
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not _allowed(alias.name):
                    found.append((node.lineno, f"imports {alias.name}"))
                elif _allowed(alias.name, numpy_only=True):
                    numpy_names.add((alias.asname or alias.name).split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            module = "." * node.level + (node.module or "")
            if node.level or not _allowed(module):
                named = module if node.module else module + node.names[0].name  # from . import x
                found.append((node.lineno, f"imports {named}"))
            elif _allowed(module, numpy_only=True):
                readers = [a.name for a in node.names if a.name in _NUMPY_READERS]
                if readers:
                    found.append((node.lineno, f"imports {readers[0]} from {module}, which "
                                               "reads a file"))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _FOREIGN_CALLS:
            found.append((node.lineno, f"calls {node.func.id}()"))
    for node in ast.walk(tree):  # np.loadtxt(...), once numpy's local names are known
        if isinstance(node, ast.Attribute) and node.attr in _NUMPY_READERS \
                and isinstance(node.value, ast.Name) and node.value.id in numpy_names:
            found.append((node.lineno, f"calls {node.value.id}.{node.attr}(), which reads a "
                                       "file"))
    return min(found) if found else None


@functools.lru_cache(maxsize=16)
def _parse(source: str) -> ast.Module | None:
    """The module's syntax tree (read, never changed; once per text: a sweep asks at every
    grid point), or None for text that is not Python."""
    try:
        return ast.parse(source)
    except (SyntaxError, ValueError):
        return None


def _allowed(module: str, *, numpy_only: bool = False) -> bool:
    top = module.split(".")[0]
    if numpy_only:
        return top == "numpy"
    return top == "numpy" or module in ALLOWED_MODULES


def parameters_read(source: str, function: str, names: tuple[str, ...],
                    argument: int = 1) -> frozenset[str] | None:
    """The ``names`` (the keys of ``params``, in order) that ``function`` reads, or None.

    ``params`` is the function's argument number ``argument`` (0-based). A key is read by
    ``params.rho``, ``params[1]`` (a constant index) or ``getattr(params, "rho")`` in the
    function, or in a function defined at the top of the same module that ``params`` is
    passed to (by position or keyword, followed as deep as it goes). Any other use of
    ``params`` (unpacking it, iterating over it, a variable index, passing it to another
    function, ``params._asdict()``) does not say which keys it reads: None (every key read),
    as for a module that is not valid Python or a function that is not a top-level ``def``.
    """
    tree = _parse(source)
    if tree is None:
        return None
    functions = {node.name: node for node in tree.body
                 if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)}
    if function not in functions:
        return None
    read: set[str] = set()
    pending = [(function, _argument(functions[function], argument, None))]
    followed: set[tuple[str, str]] = set()
    while pending:
        name, parameter = pending.pop()
        if parameter is None:  # into *args or **kwargs
            return None
        if (name, parameter) in followed:
            continue
        followed.add((name, parameter))
        for use, parent, grandparent in _uses(functions[name], parameter):
            key = _key_read(use, parent, names)
            if key is not None:
                read.add(key)
                continue
            callee = _callee(use, parent, grandparent, functions)
            if callee is None:
                return None
            pending.append(callee)
    return frozenset(read)


def _uses(function: ast.AST, parameter: str) -> Iterator[tuple[ast.Name, ast.AST, ast.AST]]:
    """Every load of the name ``parameter`` in ``function``, with its parent and grandparent."""
    parents: dict[int, ast.AST] = {}
    for node in ast.walk(function):
        for child in ast.iter_child_nodes(node):
            parents[id(child)] = node
    for node in ast.walk(function):
        if isinstance(node, ast.Name) and node.id == parameter and isinstance(node.ctx, ast.Load):
            parent = parents[id(node)]
            yield node, parent, parents.get(id(parent), parent)


def _key_read(use: ast.Name, parent: ast.AST, names: tuple[str, ...]) -> str | None:
    """The key that ``parent`` reads of ``use`` (``params.rho``, ``params[0]``), else None."""
    if isinstance(parent, ast.Attribute) and parent.value is use:
        if parent.attr in _TUPLE_ATTRIBUTES:
            return None
        return parent.attr  # a name not among the keys: Numba refuses it when compiling
    if isinstance(parent, ast.Subscript) and parent.value is use:
        index = _constant(parent.slice)
        if type(index) is int:
            return names[index] if -len(names) <= index < len(names) else ""  # Numba refuses
        return None
    if isinstance(parent, ast.Call) and isinstance(parent.func, ast.Name) \
            and parent.func.id == "getattr" and len(parent.args) >= 2 \
            and parent.args[0] is use and isinstance(parent.args[1], ast.Constant) \
            and isinstance(parent.args[1].value, str):
        return parent.args[1].value
    return None


def _constant(node: ast.AST) -> object:
    """The value of a constant expression (``1``, ``-1``), else None."""
    try:
        return ast.literal_eval(node)
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        return None


def _callee(use: ast.Name, parent: ast.AST, grandparent: ast.AST,
            functions: dict[str, ast.AST]) -> tuple[str, str | None] | None:
    """(function, its parameter) that ``use`` is passed to, for a function of the module."""
    call, keyword = parent, None
    if isinstance(parent, ast.keyword):  # f(x, p=params)
        if parent.arg is None:  # f(**params)
            return None
        call, keyword = grandparent, parent.arg
    if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name)
            and call.func.id in functions):
        return None
    callee = functions[call.func.id]
    if keyword is not None:
        return call.func.id, _argument(callee, 0, keyword)
    for position, value in enumerate(call.args):
        if value is use:
            return call.func.id, _argument(callee, position, None)
    return None  # the called name itself


def _argument(function: ast.AST, position: int, keyword: str | None) -> str | None:
    """The name of ``function``'s parameter at ``position`` (or named ``keyword``)."""
    arguments = function.args  # type: ignore[attr-defined]
    positional = [a.arg for a in (*arguments.posonlyargs, *arguments.args)]
    if keyword is not None:
        known = positional + [a.arg for a in arguments.kwonlyargs]
        return keyword if keyword in known else None
    return positional[position] if position < len(positional) else None
