"""Safe arithmetic expressions in t, for references given by u_r(t) and w_r(t)."""

from __future__ import annotations

import ast
from collections.abc import Callable

import numpy as np

_FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "sqrt": np.sqrt,
    "abs": np.abs,
    "tanh": np.tanh,
    "sign": np.sign,
}
_CONSTANTS = {"pi": np.pi, "e": np.e}
_BINARY = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.divide,
    ast.Pow: np.power,
}


class ExpressionError(ValueError):
    """An expression uses something other than numbers, t, + - * / **, and the listed functions."""


def compile_expression(text: str) -> Callable[[np.ndarray], np.ndarray]:
    """Compile ``text`` into a vectorised function of time t in [s].

    Allowed: numbers, ``t``, ``pi``, ``e``, ``+ - * / **``, and sin, cos, tan, exp, sqrt, abs,
    tanh, sign.
    """
    try:
        tree = ast.parse(text, mode="eval").body
    except SyntaxError:
        raise ExpressionError(f"cannot parse expression {text!r}") from None
    _check(tree, text)

    def evaluate(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        with np.errstate(all="ignore"):  # NaN and inf are the caller's to judge (config_load rejects them)
            return np.broadcast_to(_eval(tree, t), t.shape).astype(float)

    return evaluate


def _check(node: ast.AST, text: str) -> None:
    allowed = f"numbers, t, {', '.join(_CONSTANTS)}, + - * / **, {', '.join(_FUNCTIONS)}"
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
        return
    if isinstance(node, ast.Name) and (node.id == "t" or node.id in _CONSTANTS):
        return
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        return _check(node.operand, text)
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        _check(node.left, text)
        return _check(node.right, text)
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id in _FUNCTIONS
        and len(node.args) == 1
        and not node.keywords
    ):
        return _check(node.args[0], text)
    raise ExpressionError(f"expression {text!r} may use only {allowed}")


def _eval(node: ast.AST, t: np.ndarray) -> np.ndarray:
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float):  # the only constants _check allows
        return np.asarray(float(node.value))
    if isinstance(node, ast.Name):
        return t if node.id == "t" else np.asarray(_CONSTANTS[node.id])
    if isinstance(node, ast.UnaryOp):
        value = _eval(node.operand, t)
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_eval(node.left, t), _eval(node.right, t))
    assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
    return _FUNCTIONS[node.func.id](_eval(node.args[0], t))
