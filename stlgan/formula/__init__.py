"""Formulas: syntax (AST, parser, printer), pure edits and exact robustness. No torch here.

The AST and the printer load with the package (``str(formula)`` prints through the printer); the
other submodules are imported on first use, so ``from stlgan.formula import parse`` does not pay
for the robustness code and vice versa.
"""

from __future__ import annotations

import importlib
from typing import Any

from stlgan.formula.ast import (
    FALSE,
    NODE_TYPES,
    TRUE,
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)
from stlgan.formula.printer import STYLES, to_string  # loading the printer also makes str(formula) work

_LAZY = {
    "parse": "stlgan.formula.parser",
    "parse_file": "stlgan.formula.parser",
    "robustness": "stlgan.formula.semantics",
    "satisfied": "stlgan.formula.semantics",
    "add_conjunct": "stlgan.formula.edit",
    "replace": "stlgan.formula.edit",
    "remove": "stlgan.formula.edit",
    "simplify": "stlgan.formula.edit",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'stlgan.formula' has no attribute {name!r}")


__all__ = [
    "FALSE",
    "NODE_TYPES",
    "TRUE",
    "Always",
    "And",
    "Const",
    "Eventually",
    "Formula",
    "Implies",
    "Interval",
    "Not",
    "Or",
    "Predicate",
    "Until",
    "STYLES",
    "to_string",
    *_LAZY,
]
