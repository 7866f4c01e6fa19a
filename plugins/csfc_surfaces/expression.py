"""Surfaces given by formulas: ``x(u, v)``, ``y(u, v)``, ``z(u, v)`` in millimetres.

The formulas are parsed with :func:`ast.parse` and checked node by node
against a short allow-list (numbers, ``u``, ``v``, ``pi``, ``e``, the operators
``+ - * / **`` and ``^``, unary ``+``/``-`` and the functions in
:data:`FUNCTIONS`), then translated into our own expression graph
(:mod:`._symbolic`). User text is never passed to ``eval``, ``exec`` or
``compile``; all arithmetic is float64 numpy, so ``9**9**9`` is simply ``inf``.

``^`` means power, as CAM users write it, with the precedence of ``**``
(``u^2 + 1`` is ``u**2 + 1``): the text is rewritten ``^`` -> ``**`` before
parsing, because Python's ``^`` binds more loosely than ``+``.

Derivatives up to second order are exact: the graph is differentiated
symbolically once at load time (see :mod:`._symbolic` for why), and the
18 component formulas (S, Su, Sv, Suu, Suv, Svv times x, y, z) are compiled
into one program that shares common subexpressions.

``flip_normal = true`` reverses the normal (so the tool comes from the other
side) by reparametrising ``v -> v0 + v1 - v``: the job's (u, v) point is
``S(u, v0 + v1 - v)`` of the formulas, so region loops and grids are given in
this mirrored v.

Examples
--------
>>> s = ExpressionSurface("u", "v", "u^2 + v*v")
>>> d = s.derivatives(0.5, 0.25)
>>> d.S.tolist(), d.Su.tolist(), d.Suu.tolist()
([0.5, 0.25, 0.3125], [1.0, 0.0, 1.0], [0.0, 0.0, 2.0])
>>> ExpressionSurface("u", "v", "__import__('os').system('x')")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
csfc_core.contracts.errors.InputError: surface.z: attribute access ('.system') not allowed at column 18; only calls of sin, ...
"""

from __future__ import annotations

import ast
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.interfaces import LoadContext, SurfaceLoader
from csfc_core.contracts.schema import BOOLEAN, POINT2, REQUIRED, STRING, Option, Schema

from ._symbolic import FUNCTIONS, Graph, Node, Program

#: Limits checked before any work: characters, syntax nodes, nesting depth
#: (a chain of + and - or of * and / counts as one level).
MAX_LENGTH = 4000
MAX_NODES = 2000
MAX_DEPTH = 100
#: Points evaluated per batch: keeps the temporaries of one batch in cache.
CHUNK = 8192

_CONSTANTS = {"pi": np.pi, "e": np.e}
_BINARY = {ast.Add: "add", ast.Sub: "sub", ast.Mult: "mul", ast.Div: "div", ast.Pow: "pow"}
_OPERATOR_TEXT = {
    ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.LShift: "<<", ast.RShift: ">>",
    ast.BitOr: "|", ast.BitAnd: "&", ast.BitXor: "^", ast.Not: "not", ast.Invert: "~",
}
_SYNTAX_TEXT = {
    ast.Attribute: "attribute access", ast.Subscript: "subscripts", ast.Lambda: "lambdas",
    ast.ListComp: "comprehensions", ast.SetComp: "comprehensions", ast.DictComp: "comprehensions",
    ast.GeneratorExp: "comprehensions", ast.Compare: "comparisons", ast.BoolOp: "'and'/'or'",
    ast.JoinedStr: "f-strings", ast.IfExp: "'if'/'else'", ast.NamedExpr: "':='",
    ast.List: "lists", ast.Tuple: "tuples", ast.Set: "sets", ast.Dict: "dictionaries",
    ast.Starred: "starred arguments", ast.Slice: "slices", ast.Await: "'await'",
}
_SAME_LEVEL = ({ast.Add, ast.Sub}, {ast.Mult, ast.Div})


class _Text:
    """The formula with ``^`` rewritten to ``**``, mapping columns back for messages."""

    def __init__(self, text: str):
        self.lines: list[str] = []
        self.columns: list[list[int]] = []  # per line: rewritten column -> original column
        for line in text.replace("\r\n", "\n").replace("\r", "\n").split("\n"):
            new, cols = [], []
            for k, ch in enumerate(line):
                new.append("**" if ch == "^" else ch)
                cols += [k, k] if ch == "^" else [k]
            self.lines.append("".join(new))
            self.columns.append(cols + [len(line)])
        full = "\n".join(self.lines)
        # Python rejects leading blanks ("unexpected indent"): drop them, remember the shift.
        self.rewritten = full.lstrip()
        self._rewritten_lines = self.rewritten.split("\n")
        blanks = full[: len(full) - len(self.rewritten)]
        self._skip_lines, self._skip_columns = blanks.count("\n"), len(blanks.rpartition("\n")[2])

    def where(self, lineno: int | None, char_offset: int | None) -> str:
        """'column C' (or 'line L, column C'), 1-based, in the user's text."""
        lineno, char_offset = lineno or 1, char_offset or 0
        if lineno == 1:
            char_offset += self._skip_columns
        row = min(max(lineno - 1 + self._skip_lines, 0), len(self.lines) - 1)
        cols = self.columns[row]
        column = cols[min(max(char_offset, 0), len(cols) - 1)] + 1
        return f"column {column}" if len(self.lines) == 1 else f"line {row + 1}, column {column}"

    def at(self, node: ast.AST) -> str:
        """Where ``node`` starts; an operator or attribute is located more precisely."""
        lineno, offset = node.lineno, node.col_offset
        if isinstance(node, ast.Attribute):  # point at ".name", not at the start of the object
            lineno, offset = node.end_lineno, node.end_col_offset - len(node.attr.encode())
        elif isinstance(node, (ast.BinOp, ast.Subscript)):  # the operator or "[" after the left part
            left = node.left if isinstance(node, ast.BinOp) else node.value
            lineno, offset = left.end_lineno, left.end_col_offset
            line = self._line(lineno).encode()
            while offset < len(line) and line[offset : offset + 1] in b" \t)":
                offset += 1
        line = self._line(lineno)  # ast offsets count UTF-8 bytes
        return self.where(lineno, len(line.encode()[:offset].decode(errors="ignore")))

    def _line(self, lineno: int) -> str:
        return self._rewritten_lines[lineno - 1]


def parse_expression(text: Any, graph: Graph, variables: dict[str, Node], *, source=None, field=None) -> Node:
    """Check ``text`` against the allow-list and build its node in ``graph``.

    ``variables`` maps ``"u"`` and ``"v"`` to the nodes they stand for.
    Raises :class:`InputError` (with ``source`` and ``field``) naming what is
    not allowed and where.
    """

    def fail(reason: str) -> InputError:
        return InputError(reason, source=source, field=field)

    if not isinstance(text, str):
        raise fail(f"must be a string (a formula in u and v), got {type(text).__name__} {text!r:.40}")
    if not text.strip():
        raise fail("is empty: write a formula in u and v, e.g. \"100*u - 50\"")
    if len(text) > MAX_LENGTH:
        raise fail(f"is too long ({len(text)} characters, at most {MAX_LENGTH})")
    where = _Text(text)
    try:
        tree = ast.parse(where.rewritten, mode="eval")
    except SyntaxError as exc:
        raise fail(f"is not a valid formula: {exc.msg} at {where.where(exc.lineno, (exc.offset or 1) - 1)}") from None
    except (RecursionError, MemoryError):
        raise fail("nests too deeply (Python's parser gave up)") from None
    except ValueError as exc:  # e.g. null bytes
        raise fail(f"is not a valid formula: {exc}") from None
    _check_size(tree.body, fail)
    return _build(tree.body, graph, variables, where, fail)


def _check_size(root: ast.expr, fail) -> None:
    count, stack = 0, [(root, 1)]
    while stack:
        node, depth = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise fail(f"is too large (more than {MAX_NODES} terms)")
        if depth > MAX_DEPTH:
            raise fail(f"nests too deeply (more than {MAX_DEPTH} levels)")
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.expr):
                chain = isinstance(node, ast.BinOp) and isinstance(child, ast.BinOp) and any(
                    type(node.op) in level and type(child.op) in level for level in _SAME_LEVEL
                )
                stack.append((child, depth if chain else depth + 1))


def _build(root: ast.expr, graph: Graph, variables: dict[str, Node], where: _Text, fail) -> Node:
    # Iterative post-order walk: check a node on the way down (leftmost error
    # first), build it from its operands on the way up.
    built: dict[int, Node] = {}
    stack: list[tuple[ast.expr, bool]] = [(root, False)]
    while stack:
        node, ready = stack.pop()
        if ready:
            built[id(node)] = _make(node, [built[id(c)] for c in _operands(node)], graph, variables)
            continue
        _check(node, where, fail)
        stack.append((node, True))
        stack.extend((c, False) for c in reversed(_operands(node)))
    return built[id(root)]


def _operands(node: ast.expr) -> list[ast.expr]:
    if isinstance(node, ast.BinOp):
        return [node.left, node.right]
    if isinstance(node, ast.UnaryOp):
        return [node.operand]
    if isinstance(node, ast.Call):
        return list(node.args)
    return []


def _check(node: ast.expr, where: _Text, fail) -> None:
    at = where.at(node)
    allowed_functions = ", ".join(FUNCTIONS)
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = {str: "strings", bytes: "bytes", complex: "complex numbers", bool: "True/False"}
            raise fail(f"{kind.get(type(value), repr(value))} not allowed at {at}; only real numbers")
        try:
            finite = np.isfinite(float(value))
        except OverflowError:
            finite = False
        if not finite:
            raise fail(f"number too large at {at}")
    elif isinstance(node, ast.Name):
        if node.id in FUNCTIONS:
            raise fail(f"'{node.id}' at {at} is a function: call it, e.g. {node.id}(u)")
        if node.id not in ("u", "v", *_CONSTANTS):
            raise fail(f"unknown name '{node.id}' at {at}; allowed names: u, v, pi, e")
    elif isinstance(node, ast.BinOp):
        if type(node.op) not in _BINARY:
            raise fail(f"operator '{_OPERATOR_TEXT.get(type(node.op), '?')}' not allowed at {at}")
    elif isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, (ast.UAdd, ast.USub)):
            raise fail(f"operator '{_OPERATOR_TEXT.get(type(node.op), '?')}' not allowed at {at}")
    elif isinstance(node, ast.Call):
        func = node.func
        if not isinstance(func, ast.Name):
            what = _SYNTAX_TEXT.get(type(func), f"calling {type(func).__name__}")
            if isinstance(func, ast.Attribute):
                what += f" ('.{func.attr}')"
            raise fail(f"{what} not allowed at {where.at(func)}; only calls of {allowed_functions}")
        if func.id in ("u", "v", *_CONSTANTS):
            raise fail(f"'{func.id}' at {at} is not a function")
        if func.id not in FUNCTIONS:
            raise fail(f"unknown function '{func.id}' at {at}; allowed: {allowed_functions}")
        if node.keywords:
            raise fail(f"keyword arguments not allowed at {where.at(node.keywords[0].value)}")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                raise fail(f"starred arguments not allowed at {where.at(arg)}")
        arity = FUNCTIONS[func.id][0]
        if len(node.args) != arity:
            plural = "" if arity == 1 else "s"
            raise fail(f"{func.id}() takes {arity} argument{plural}, got {len(node.args)}, at {at}")
    else:
        what = _SYNTAX_TEXT.get(type(node), f"'{type(node).__name__}' syntax")
        if isinstance(node, ast.Attribute):
            what += f" ('.{node.attr}')"
        raise fail(f"{what} not allowed at {at}")


def _make(node: ast.expr, args: list[Node], graph: Graph, variables: dict[str, Node]) -> Node:
    if isinstance(node, ast.Constant):
        return graph.const(float(node.value))
    if isinstance(node, ast.Name):
        return variables[node.id] if node.id in variables else graph.const(_CONSTANTS[node.id])
    if isinstance(node, ast.BinOp):
        return graph.apply(_BINARY[type(node.op)], *args)
    if isinstance(node, ast.UnaryOp):
        return graph.apply("neg", args[0]) if isinstance(node.op, ast.USub) else args[0]
    return graph.apply(node.func.id, *args)  # a checked ast.Call


class ExpressionSurface(Surface):
    """S(u, v) = (x, y, z) from three formulas, with exact derivatives.

    Parameters
    ----------
    x, y, z : str
        Formulas in u and v (mm); see the module docstring for the syntax.
    u, v : (lo, hi)
        The parametric domain.
    flip_normal : bool
        Reverse the normal by evaluating the formulas at ``v0 + v1 - v``.
    source, section : str, optional
        Where the formulas come from, for error messages (``job.toml``, ``surface``).
    """

    def __init__(self, x: str, y: str, z: str, u=(0.0, 1.0), v=(0.0, 1.0), *, flip_normal=False,
                 source: str | None = None, section: str = "surface"):
        self.domain = ((float(u[0]), float(u[1])), (float(v[0]), float(v[1])))
        self.formulas = {"x": x, "y": y, "z": z}
        self.flip_normal = bool(flip_normal)
        self.origin = ": ".join(p for p in (source, section) if p)
        g = Graph()
        vu, vv = g.var("u"), g.var("v")
        (v0, v1) = self.domain[1]
        variables = {"u": vu, "v": g.apply("sub", g.const(v0 + v1), vv) if flip_normal else vv}
        field = f"{section}." if section else ""
        S = [parse_expression(self.formulas[k], g, variables, source=source, field=field + k) for k in "xyz"]
        Su, Sv = [g.diff(c, "u") for c in S], [g.diff(c, "v") for c in S]
        second = [g.diff(c, "u") for c in Su] + [g.diff(c, "v") for c in Su] + [g.diff(c, "v") for c in Sv]
        self.graph = g
        self._first = Program(S + Su + Sv)
        self._second = Program(S + Su + Sv + second)

    def __repr__(self) -> str:
        f = self.formulas
        return f"ExpressionSurface(x={f['x']!r}, y={f['y']!r}, z={f['z']!r}, domain={self.domain})"

    def derivatives(self, u: ArrayLike, v: ArrayLike, order: int = 2) -> Derivatives:
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        shape = u.shape
        uf, vf = u.ravel(), v.ravel()
        program = self._second if order >= 2 else self._first
        groups = 6 if order >= 2 else 3
        out = np.empty((groups, uf.size, 3))
        for start in range(0, uf.size, CHUNK):
            part = slice(start, start + CHUNK)
            for k, value in enumerate(program(uf[part], vf[part])):
                out[k // 3, part, k % 3] = value
        arrays = [a.reshape(shape + (3,)) for a in out]
        return Derivatives(*arrays)


def _check_ranges(table: dict[str, Any]) -> None:
    for key in ("u", "v"):
        lo, hi = table[key]
        if not lo < hi:
            raise InputError(f"must be [lo, hi] with lo < hi, got [{lo:g}, {hi:g}]", field=key)


class ExpressionSurfaceLoader(SurfaceLoader):
    """The ``expression`` surface kind."""

    name = "expression"
    description = "Surface from formulas x(u, v), y(u, v), z(u, v) with exact derivatives"
    options = Schema(
        [
            Option("x", STRING, "Formula for x in u and v (numbers, u, v, pi, e, + - * / ** ^, functions).",
                   default=REQUIRED, unit="mm"),
            Option("y", STRING, "Formula for y.", default=REQUIRED, unit="mm"),
            Option("z", STRING, "Formula for z.", default=REQUIRED, unit="mm"),
            Option("u", POINT2, "Parameter range [lo, hi] of u.", default=[0.0, 1.0]),
            Option("v", POINT2, "Parameter range [lo, hi] of v.", default=[0.0, 1.0]),
            Option("flip_normal", BOOLEAN, "Reverse the surface normal (tool side) by running v backwards: "
                   "(u, v) in the job means S(u, v0 + v1 - v) of the formulas.", default=False),
        ],
        check=_check_ranges,
    )

    def load(self, options: dict[str, Any], context: LoadContext) -> ExpressionSurface:
        # Validating again is harmless for validated options and protects direct callers.
        table = {k: val for k, val in options.items() if k != "kind"}
        o = self.options.validate(table, source=context.source, section=context.section)
        return ExpressionSurface(o["x"], o["y"], o["z"], o["u"], o["v"], flip_normal=o["flip_normal"],
                                 source=context.source, section=context.section)
