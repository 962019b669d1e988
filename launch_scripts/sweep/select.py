"""Row selections for ``--record-when``: a small expression over a row's columns.

    escaped                       a run where an intruder got through (a kind's alias)
    min_margin < -0.1 and W_rose  names are the row's columns (numbers, true/false) or aliases
    missed > 0 or failed

Only names, numbers, strings, true/false, comparisons, ``and``/``or``/``not`` and parentheses:
the expression is parsed with :mod:`ast` and walked, never evaluated as Python.
"""

from __future__ import annotations

import ast
import operator
from collections.abc import Callable
from typing import Any

from launch_scripts.outcomes import of as outcomes
from launch_scripts.sweep.table import columns
from picket.config import ConfigError

#: Names that are not columns, for every kind (a kind adds its own: its Outcomes.aliases).
_COMMON_ALIASES: dict[str, Callable[[dict[str, Any]], Any]] = {
    "failed": lambda r: r.get("status") != "finished",
    "finished": lambda r: r.get("status") == "finished",
}
_CMP = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
        ast.Eq: operator.eq, ast.NotEq: operator.ne}


def _value(v: Any) -> Any:
    """A CSV cell as a value: '' -> None, 'True'/'False' -> bool, numbers -> float, else the string."""
    if v is None or isinstance(v, (bool, int, float)):
        return v
    if v == "":
        return None
    if v in ("True", "False"):
        return v == "True"
    try:
        return float(v)
    except ValueError:
        return v


class Selector:
    """``Selector(expr, kind)(row) -> bool``. ConfigError (naming ``--record-when``) on a bad one."""

    def __init__(self, expr: str, kind: str):
        self.expr = expr
        names = {**_COMMON_ALIASES, **outcomes(kind).aliases}
        self._names = names
        self._cols = set(columns(kind))
        try:
            self._tree = ast.parse(expr, mode="eval").body
        except SyntaxError as e:
            raise ConfigError("--record-when", f"not an expression: {expr!r} ({e.msg})") from None
        self._check(self._tree)

    def _check(self, n: ast.AST) -> None:
        if isinstance(n, ast.BoolOp):
            for v in n.values:
                self._check(v)
        elif isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.Not):
            self._check(n.operand)
        elif isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub) and isinstance(n.operand, ast.Constant):
            pass
        elif isinstance(n, ast.Compare):
            if not all(type(op) in _CMP for op in n.ops):
                raise ConfigError("--record-when", "comparisons are <, <=, >, >=, ==, !=")
            for v in [n.left, *n.comparators]:
                self._check(v)
        elif isinstance(n, ast.Name):
            if n.id not in self._names and n.id not in self._cols and n.id not in ("true", "false"):
                raise ConfigError("--record-when", f"unknown name {n.id!r}; use a column of the table "
                                  f"or one of {sorted(self._names)}")
        elif not (isinstance(n, ast.Constant) and isinstance(n.value, (int, float, str, bool))):
            raise ConfigError("--record-when", f"not allowed in a selection: {ast.unparse(n)!r}")

    def _eval(self, n: ast.AST, row: dict[str, Any]) -> Any:
        if isinstance(n, ast.BoolOp):
            vals = (bool(self._eval(v, row)) for v in n.values)
            return all(vals) if isinstance(n.op, ast.And) else any(vals)
        if isinstance(n, ast.UnaryOp):
            v = self._eval(n.operand, row)
            return (not v) if isinstance(n.op, ast.Not) else -v
        if isinstance(n, ast.Compare):
            left = self._eval(n.left, row)
            for op, c in zip(n.ops, n.comparators):
                right = self._eval(c, row)
                try:
                    if left is None or right is None or not _CMP[type(op)](left, right):
                        return False
                except TypeError:
                    return False
                left = right
            return True
        if isinstance(n, ast.Name):
            if n.id in ("true", "false"):
                return n.id == "true"
            if n.id in self._names:
                return self._names[n.id](row)
            return _value(row.get(n.id))
        return n.value  # type: ignore[attr-defined]  # an ast.Constant: the only node the checker lets reach here

    def __call__(self, row: dict[str, Any]) -> bool:
        return bool(self._eval(self._tree, row))
