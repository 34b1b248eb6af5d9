"""A small safe evaluator for input expressions such as ``"2*cos(t)"``.

Only numbers, the name ``t``, the constants ``pi`` and ``e``, the operators + - * / ** and
unary minus, and the functions sin cos tan exp sqrt abs are accepted. The expression is
parsed with :mod:`ast`, checked node by node, and turned into a tree of small Python
closures; nothing is ever passed to ``eval``. Exponents are limited to |p| <= 64 so that a
scene cannot ask for a number with millions of digits.
"""
from __future__ import annotations

import ast
import math
import operator

from .errors import InputError

FUNCTIONS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp,
             "sqrt": math.sqrt, "abs": abs}
CONSTANTS = {"pi": math.pi, "e": math.e}
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
MAX_EXPONENT = 64.0
MAX_LENGTH = 500


def _pow(a, b):
    if abs(b) > MAX_EXPONENT:
        raise InputError(f"exponent {b:g} is too large (|exponent| <= {MAX_EXPONENT:g})")
    r = float(a) ** float(b)
    if isinstance(r, complex):
        raise ValueError(f"({a:g})**{b:g} is not a real number")
    return r


def _build(node, src):
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        val = float(node.value)
        return lambda t: val
    if isinstance(node, ast.Name):
        if node.id == "t":
            return lambda t: t
        if node.id in CONSTANTS:
            val = CONSTANTS[node.id]
            return lambda t: val
        raise InputError(f"unknown name {node.id!r} in {src!r}; allowed: t, pi, e, {', '.join(FUNCTIONS)}")
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        f = _build(node.operand, src)
        return (lambda t: -f(t)) if isinstance(node.op, ast.USub) else f
    if isinstance(node, ast.BinOp):
        left, right = _build(node.left, src), _build(node.right, src)
        if isinstance(node.op, ast.Pow):
            if isinstance(node.right, ast.Constant):
                _pow(1.0, float(node.right.value))  # reject a huge literal exponent at once
            return lambda t: _pow(left(t), right(t))
        op = _BINOPS.get(type(node.op))
        if op is None:
            raise InputError(f"operator {type(node.op).__name__} is not allowed in {src!r} (use + - * / **)")
        return lambda t: op(left(t), right(t))
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            what = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)[:40]
            raise InputError(f"function {what!r} is not allowed in {src!r}; allowed: {', '.join(FUNCTIONS)}")
        if node.keywords or len(node.args) != 1:
            raise InputError(f"{node.func.id}() takes exactly one positional argument in {src!r}")
        fn, arg = FUNCTIONS[node.func.id], _build(node.args[0], src)
        return lambda t: fn(arg(t))
    raise InputError(f"{type(node).__name__} is not allowed in expression {src!r} "
                     "(numbers, t, pi, e, + - * / **, sin cos tan exp sqrt abs)")


def compile_expression(src):
    """A function of t for a number or an expression string; raises InputError if unsafe."""
    if isinstance(src, bool):
        raise InputError(f"expected a number or an expression in t, got {src!r}")
    if isinstance(src, (int, float)):
        val = float(src)
        if not math.isfinite(val):
            raise InputError(f"input value must be finite, got {src!r}")
        return lambda t: val
    if not isinstance(src, str):
        raise InputError(f"expected a number or an expression in t, got {type(src).__name__} {src!r}")
    if len(src) > MAX_LENGTH:
        raise InputError(f"expression longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(src.strip(), mode="eval")
    except SyntaxError as exc:
        raise InputError(f"cannot parse expression {src!r}: {exc.msg}") from exc
    f = _build(tree.body, src)

    def checked(t, _f=f):
        try:
            val = float(_f(t))
        except (OverflowError, ZeroDivisionError, ValueError) as exc:
            raise InputError(f"expression {src!r} cannot be evaluated at t = {t:g}: {exc}") from exc
        if not math.isfinite(val):
            raise InputError(f"expression {src!r} is not finite at t = {t:g} (got {val})")
        return val

    checked(0.0)
    return checked
