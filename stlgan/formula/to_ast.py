"""Parse tree → AST: the lark Transformer that builds a formula bottom-up, without recursion.

Predicates are normalised here (signal terms to the left, constants to the right, ``1 < x`` read
as ``x > 1``, a signal written twice has its coefficients added, a comparison without signals
decided at once); window bounds are checked (whole numbers, ``a ≤ b``, at most
:data:`MAX_WINDOW_STEPS`). Every problem is an :class:`~stlgan.errors.StlSyntaxError` at the token
that causes it.
"""

from __future__ import annotations

import math
from decimal import Decimal, InvalidOperation

from lark import Token, Transformer_NonRecursive, v_args

from stlgan.errors import StlSyntaxError
from stlgan.formula.ast import (
    FALSE,
    TRUE,
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)
from stlgan.formula.grammar import signal_name_problem
from stlgan.formula.syntax_errors import error_at, shorten

__all__ = ["MAX_WINDOW_STEPS", "ToAst"]

#: The largest window bound, in steps (``G[0,10^18]`` is allowed and means "to the end" of any real
#: trace; a larger bound would not fit the 64-bit integers the evaluators index with).
MAX_WINDOW_STEPS = 10**18
_COMPARISON_OPS = {"≤": "<=", "≥": ">=", "<=": "<=", ">=": ">=", "<": "<", ">": ">"}
_MIRRORED = {"<": ">", "<=": ">=", ">": "<", ">=": "<="}


@v_args(inline=True)
class ToAst(Transformer_NonRecursive[Token, Formula]):
    """Builds the AST bottom-up, without recursion (a deep formula cannot exhaust the stack).

    Raises StlSyntaxError or FormulaDepthError, wrapped by lark in VisitError.
    """

    __visit_tokens__ = False  # tokens are read by the rules that hold them

    def __init__(self, text: str, source: str):
        super().__init__()
        self._text = text
        self._source = source

    def start(self, formula: Formula) -> Formula:
        return formula

    def implies(self, left: Formula, right: Formula) -> Formula:
        return Implies(left, right)

    def disjunction(self, *operands: Formula) -> Formula:
        return Or(operands)

    def conjunction(self, *operands: Formula) -> Formula:
        return And(operands)

    def until(self, left: Formula, interval: Interval | None, right: Formula) -> Formula:
        return Until(left, right, interval)

    def negation(self, child: Formula) -> Formula:
        return Not(child)

    def always(self, interval: Interval | None, child: Formula) -> Formula:
        return Always(child, interval)

    def eventually(self, interval: Interval | None, child: Formula) -> Formula:
        return Eventually(child, interval)

    def true(self, _token: Token) -> Formula:
        return TRUE

    def false(self, _token: Token) -> Formula:
        return FALSE

    # -- predicates ------------------------------------------------------------------------

    def term(self, *tokens: Token) -> tuple[float, str | None]:
        """``[+|-] (NUMBER | NAME | NUMBER * NAME)`` → ``(coefficient, signal or None)``."""
        sign = 1.0
        if tokens[0].type == "ADD_OP":
            sign = -1.0 if tokens[0] == "-" else 1.0
            tokens = tokens[1:]
        if tokens[0].type == "NAME":
            return sign, self._signal(tokens[0])
        value = sign * self._number(tokens[0])
        name = self._signal(tokens[2]) if len(tokens) == 3 else None
        return value, name

    def _signal(self, token: Token) -> str:
        """A signal name; a keyword the lexer let through after a comparison (``0 < true``) is refused."""
        problem = signal_name_problem(str(token))
        if problem is not None:
            raise self._error(token, problem, "a signal name")
        return str(token)

    def sum(self, *items: tuple[float, str | None] | Token) -> list[tuple[float, str | None]]:
        terms: list[tuple[float, str | None]] = []
        sign = 1.0
        for item in items:
            if isinstance(item, Token):  # ADD_OP between terms
                sign = -1.0 if item == "-" else 1.0
            else:
                coef, name = item
                terms.append((-coef if sign < 0 else coef, name))
        return terms

    def comparison(
        self, left: list[tuple[float, str | None]], op_token: Token, right: list[tuple[float, str | None]]
    ) -> Formula:
        op = _COMPARISON_OPS[str(op_token)]
        if all(name is None for _, name in left) and any(name is not None for _, name in right):
            left, right, op = right, left, _MIRRORED[op]  # `1 < x` reads as `x > 1`
        coefficients: dict[str, float] = {}
        left_constant = 0.0
        right_constant = 0.0
        for side, factor in ((left, 1.0), (right, -1.0)):
            for coef, name in side:
                if name is None:
                    if factor > 0:
                        left_constant += coef
                    else:
                        right_constant += coef
                elif name in coefficients:
                    coefficients[name] += factor * coef
                else:
                    coefficients[name] = coef if factor > 0 else -coef
        bound = right_constant - left_constant if left_constant else right_constant
        if not all(map(math.isfinite, (bound, *coefficients.values()))):
            raise self._error(
                op_token, "the predicate's numbers add up to more than a float can hold", "smaller numbers"
            )
        if not coefficients:
            return TRUE if _compare(0.0, op, bound) else FALSE
        return Predicate(tuple((coef, name) for name, coef in coefficients.items()), op, bound)  # type: ignore[arg-type]

    def _number(self, token: Token) -> float:
        value = float(token)
        if not math.isfinite(value):
            raise self._error(token, f"the number {shorten(token)} is too large", "a finite number")
        return value

    # -- intervals -------------------------------------------------------------------------

    def bound(self, *tokens: Token) -> tuple[Token, str, Decimal | None]:
        """A window bound → ``(first token, text as written, exact value)``; value None for a name."""
        text = "".join(tokens)
        if tokens[-1].type == "NAME":
            return tokens[0], text, None
        try:
            return tokens[0], text, Decimal(text)  # exact: 1e18 and 999999999999999999 stay apart
        except InvalidOperation:  # pragma: no cover - NUMBER always reads as a Decimal
            return tokens[0], text, Decimal("NaN")

    def interval(
        self,
        open_token: Token,
        start: tuple[Token, str, Decimal | None],
        _sep: Token,
        end: tuple[Token, str, Decimal | None],
        _close: Token,
    ) -> Interval:
        steps = []
        for token, text, value in (start, end):
            shown = shorten(text)
            if value is None:
                raise self._error(
                    token,
                    f"interval bound '{shown}' is not a number of steps",
                    "a whole number of steps as in [0,24] (leave the interval out to mean 'to the end')",
                )
            if value.is_finite() and value.adjusted() > 18:  # first: rounding 1e999999 exactly is slow
                value = Decimal(MAX_WINDOW_STEPS + 1)
            if not (value.is_finite() and value == value.to_integral_value()):
                raise self._error(
                    token,
                    f"interval bound {shown} is not a whole number of steps",
                    "whole numbers as in [0,24]",
                )
            if value < 0:
                raise self._error(token, f"interval bound {shown} is negative", "0 or more steps")
            if value > MAX_WINDOW_STEPS:
                raise self._error(
                    token,
                    f"interval bound {shown} is larger than 10^18 steps",
                    "a bound of at most 10^18 (leave the interval out to mean 'to the end')",
                )
            steps.append(int(value))
        if steps[0] > steps[1]:
            raise self._error(
                open_token,
                f"empty interval [{steps[0]},{steps[1]}]: the start is after the end",
                "an interval [a,b] with a <= b",
            )
        return Interval(steps[0], steps[1])

    def _error(self, token: Token, message: str, expected: str) -> StlSyntaxError:
        return error_at(self._text, self._source, token.line or 1, token.column or 1, message, expected)


def _compare(left: float, op: str, right: float) -> bool:
    return {"<": left < right, "<=": left <= right, ">": left > right, ">=": left >= right}[op]
