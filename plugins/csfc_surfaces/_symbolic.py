"""A tiny symbolic algebra: expression graphs, exact derivatives, numpy programs.

Why symbolic differentiation: curvature needs second derivatives, and finite
differences of a user's formula lose half of the digits (first order) or most
of them (second order) whatever the step; complex-step is exact only for first
derivatives and cannot differentiate ``abs`` or ``atan2``. Differentiating the
expression graph gives Su, Sv, Suu, Suv and Svv to rounding error, and the
graph is small, so it is done once when the surface is loaded.

Design:

* A :class:`Graph` hash-conses its nodes: building the same operation on the
  same operands twice returns the *same* node, so common subexpressions (within
  one formula, across x, y, z and across all derivatives) are shared for free.
* Node constructors simplify locally: constants are folded in float64 numpy
  (``9**9**9`` becomes ``inf`` at once, never a Python big integer) and
  ``0``/``1`` operands are dropped, which keeps derivative graphs small.
* Every node is created after its operands, so node ids are a topological
  order: differentiation and evaluation are loops, not recursion, and no user
  formula can exhaust the Python stack.
* A :class:`Program` evaluates a list of output nodes over numpy arrays, each
  shared node once, freeing intermediate arrays after their last use.

Examples
--------
>>> g = Graph()
>>> u = g.var("u")
>>> f = g.apply("mul", g.const(3.0), g.apply("pow", u, g.const(2.0)))   # 3 u^2
>>> df = g.diff(f, "u")
>>> Program([f, df, g.diff(df, "u")])(np.array([2.0]), np.array([0.0]))
[array([12.]), array([12.]), 6.0]
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

#: User-callable functions: name -> (number of arguments, numpy implementation).
FUNCTIONS: dict[str, tuple[int, Callable]] = {
    "sin": (1, np.sin),
    "cos": (1, np.cos),
    "tan": (1, np.tan),
    "asin": (1, np.arcsin),
    "acos": (1, np.arccos),
    "atan": (1, np.arctan),
    "atan2": (2, np.arctan2),
    "sinh": (1, np.sinh),
    "cosh": (1, np.cosh),
    "tanh": (1, np.tanh),
    "exp": (1, np.exp),
    "log": (1, np.log),
    "sqrt": (1, np.sqrt),
    "abs": (1, np.abs),
}
#: Operators and internal functions (``sign`` appears in derivatives of ``abs``).
_OPERATIONS: dict[str, Callable] = {
    "add": np.add,
    "sub": np.subtract,
    "mul": np.multiply,
    "div": np.divide,
    "pow": np.power,
    "neg": np.negative,
    "sign": np.sign,
    **{name: fn for name, (_, fn) in FUNCTIONS.items()},
}


class Node:
    """One vertex of a :class:`Graph`: an operation on earlier nodes."""

    __slots__ = ("op", "args", "value", "id")

    def __init__(self, op: str, args: tuple["Node", ...], value: float | None, id: int):
        self.op, self.args, self.value, self.id = op, args, value, id

    def is_const(self, value: float | None = None) -> bool:
        return self.op == "const" and (value is None or self.value == value)

    def __repr__(self) -> str:
        if self.op == "const":
            return repr(self.value)
        if self.op == "var":
            return str(self.value)
        return f"{self.op}({', '.join(map(repr, self.args))})"


class Graph:
    """Hash-consed expression nodes with simplifying constructors."""

    def __init__(self) -> None:
        self._table: dict[tuple, Node] = {}
        self._count = 0
        self._derivatives: dict[str, dict[int, Node]] = {}

    def __len__(self) -> int:
        return self._count

    def _node(self, op: str, args: tuple[Node, ...] = (), value=None) -> Node:
        key = (op, value, tuple(a.id for a in args))
        node = self._table.get(key)
        if node is None:
            node = self._table[key] = Node(op, args, value, self._count)
            self._count += 1
        return node

    def const(self, value: float) -> Node:
        return self._node("const", value=float(value))

    def var(self, name: str) -> Node:
        return self._node("var", value=name)

    def apply(self, op: str, *args: Node) -> Node:
        """The node ``op(*args)``, simplified."""
        if all(a.op == "const" for a in args):
            with np.errstate(all="ignore"):
                return self.const(_OPERATIONS[op](*(np.float64(a.value) for a in args)))
        simplify = getattr(self, f"_simplify_{op}", None)
        node = simplify(*args) if simplify else None
        return node if node is not None else self._node(op, args)

    # -- local simplification: return None to keep the node as it is ----------
    def _simplify_add(self, a: Node, b: Node) -> Node | None:
        if a.is_const(0.0):
            return b
        if b.is_const(0.0):
            return a
        if b.op == "neg":
            return self.apply("sub", a, b.args[0])
        return None

    def _simplify_sub(self, a: Node, b: Node) -> Node | None:
        if b.is_const(0.0):
            return a
        if a.is_const(0.0):
            return self.apply("neg", b)
        if a is b:
            return self.const(0.0)
        if b.op == "neg":
            return self.apply("add", a, b.args[0])
        return None

    def _simplify_mul(self, a: Node, b: Node) -> Node | None:
        if b.op == "const":  # constants first, so the rules below see them
            a, b = b, a
        if a.op == "const":
            if a.value == 0.0:
                return a
            if a.value == 1.0:
                return b
            if a.value == -1.0:
                return self.apply("neg", b)
            if b.op == "mul" and b.args[0].op == "const":  # c1 (c2 x) = (c1 c2) x
                return self.apply("mul", self.apply("mul", a, b.args[0]), b.args[1])
            return self._node("mul", (a, b))
        if a.op == "neg" or b.op == "neg":  # pull signs out: (-a) b = -(a b)
            inner = self.apply("mul", a.args[0] if a.op == "neg" else a, b.args[0] if b.op == "neg" else b)
            return inner if (a.op == "neg") == (b.op == "neg") else self.apply("neg", inner)
        return None

    def _simplify_div(self, a: Node, b: Node) -> Node | None:
        if a.is_const(0.0):
            return a
        if b.op == "const":  # multiplying is faster than dividing
            with np.errstate(all="ignore"):
                return self.apply("mul", self.const(np.divide(1.0, np.float64(b.value))), a)
        return None

    def _simplify_neg(self, a: Node) -> Node | None:
        if a.op == "neg":
            return a.args[0]
        if a.op == "mul" and a.args[0].op == "const":
            return self.apply("mul", self.const(-a.args[0].value), a.args[1])
        return None

    def _simplify_pow(self, a: Node, b: Node) -> Node | None:
        if b.is_const(0.0):
            return self.const(1.0)
        if b.is_const(1.0):
            return a
        return None

    # -- differentiation ------------------------------------------------------
    def diff(self, root: Node, var: str) -> Node:
        """d root / d var, exact; derivatives of shared nodes are shared too."""
        memo = self._derivatives.setdefault(var, {})
        todo = [n for n in _reachable([root]) if n.id not in memo]
        for node in todo:  # ids are a topological order: operands come first
            memo[node.id] = self._rule(node, [memo[a.id] for a in node.args], var)
        return memo[root.id]

    def _rule(self, n: Node, d: list[Node], var: str) -> Node:
        A = self.apply
        c = self.const
        if n.op == "const":
            return c(0.0)
        if n.op == "var":
            return c(1.0 if n.value == var else 0.0)
        a = n.args[0]
        da = d[0]
        if n.op in ("add", "sub"):
            return A(n.op, da, d[1])
        if n.op == "neg":
            return A("neg", da)
        if n.op == "mul":
            return A("add", A("mul", da, n.args[1]), A("mul", a, d[1]))
        if n.op == "div":  # (a/b)' = (a' - (a/b) b') / b
            return A("div", A("sub", da, A("mul", n, d[1])), n.args[1])
        if n.op == "pow":
            b, db = n.args[1], d[1]
            if b.op == "const":  # keeps x**2 finite at x = 0, unlike the general rule
                return A("mul", A("mul", b, A("pow", a, c(b.value - 1.0))), da)
            return A("mul", n, A("add", A("mul", db, A("log", a)), A("div", A("mul", b, da), a)))
        if n.op == "atan2":  # atan2(y, x)' = (x y' - y x') / (x^2 + y^2)
            y, x = n.args
            r2 = A("add", A("mul", x, x), A("mul", y, y))
            return A("div", A("sub", A("mul", x, da), A("mul", y, d[1])), r2)
        return A("mul", self._outer(n, a), da)

    def _outer(self, n: Node, a: Node) -> Node:
        """f'(a) for the one-argument function node ``n = f(a)``."""
        A = self.apply
        one = self.const(1.0)
        square = A("mul", a, a)
        rules: dict[str, Callable[[], Node]] = {
            "sin": lambda: A("cos", a),
            "cos": lambda: A("neg", A("sin", a)),
            "tan": lambda: A("add", one, A("mul", n, n)),
            "asin": lambda: A("div", one, A("sqrt", A("sub", one, square))),
            "acos": lambda: A("neg", A("div", one, A("sqrt", A("sub", one, square)))),
            "atan": lambda: A("div", one, A("add", one, square)),
            "sinh": lambda: A("cosh", a),
            "cosh": lambda: A("sinh", a),
            "tanh": lambda: A("sub", one, A("mul", n, n)),
            "exp": lambda: n,
            "log": lambda: A("div", one, a),
            "sqrt": lambda: A("div", self.const(0.5), n),
            "abs": lambda: A("sign", a),
            "sign": lambda: self.const(0.0),
        }
        return rules[n.op]()


def _reachable(roots: Sequence[Node]) -> list[Node]:
    """All nodes the roots depend on (roots included), in topological order."""
    seen: dict[int, Node] = {}
    stack = list(roots)
    while stack:
        node = stack.pop()
        if node.id not in seen:
            seen[node.id] = node
            stack.extend(node.args)
    return [seen[i] for i in sorted(seen)]


def _power(exponent: float) -> Callable:
    # numpy's generic power is several times slower than these special cases.
    special = {2.0: np.square, 0.5: np.sqrt, -1.0: np.reciprocal, -0.5: lambda x: 1.0 / np.sqrt(x)}
    if exponent in special:
        return special[exponent]
    if exponent == 3.0:
        return lambda x: x * x * x
    return lambda x: np.power(x, exponent)


class Program:
    """Evaluates output nodes on arrays of u and v (each shared node once).

    Calling it returns one value per output: an array, or a float for outputs
    that do not depend on u and v. Inputs may be real or complex arrays.
    """

    def __init__(self, outputs: Sequence[Node]):
        nodes = _reachable(outputs)
        slot = {n.id: k for k, n in enumerate(nodes)}
        self._initial: list = [n.value if n.op == "const" else None for n in nodes]
        self._inputs = [(slot[n.id], n.value) for n in nodes if n.op == "var"]
        self._steps: list[tuple[int, Callable, tuple[int, ...]]] = []
        for n in nodes:
            if n.op == "pow" and n.args[1].op == "const":
                self._steps.append((slot[n.id], _power(n.args[1].value), (slot[n.args[0].id],)))
            elif n.op not in ("const", "var"):
                self._steps.append((slot[n.id], _OPERATIONS[n.op], tuple(slot[a.id] for a in n.args)))
        self._outputs = [slot[n.id] for n in outputs]
        # Free each intermediate array right after the step that last reads it.
        last_use = {s: k for k, (_, _, args) in enumerate(self._steps) for s in args}
        keep = set(self._outputs)
        self._free = [[] for _ in self._steps]
        for s, k in last_use.items():
            if s not in keep and self._initial[s] is None:
                self._free[k].append(s)

    def __len__(self) -> int:
        return len(self._steps)

    def __call__(self, u: np.ndarray, v: np.ndarray) -> list:
        values = list(self._initial)
        for s, name in self._inputs:
            values[s] = u if name == "u" else v
        with np.errstate(all="ignore"):  # non-finite results are reported by the surface check
            for (out, fn, args), free in zip(self._steps, self._free):
                values[out] = fn(*[values[a] for a in args])
                for s in free:
                    values[s] = None
        return [values[s] for s in self._outputs]
