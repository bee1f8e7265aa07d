"""Formula → text in five styles, parenthesised only where precedence, nesting or readability need it.

Styles:

- ``ascii`` (canonical): ``G[0,24] (p_y < 4) & F[0,8] (d_g1 < 0.5)``. Reads back with
  :func:`stlgan.formula.parse` to the same tree, and printing it again gives the same text.
- ``unicode``: ``□[0,24] (p_y < 4) ∧ ◇[0,8] (d_g1 < 0.5)`` (also reads back).
- ``latex``: ``\\square_{[0,24]} (p_{y} < 4) \\land \\lozenge_{[0,8]} (d_{g1} < 0.5)``, for a paper.
- ``rtamt``: a specification rtamt's ``StlDiscreteTimeSpecification`` parses (``always[0:24]``,
  ``and``, ...); every operand is parenthesised so rtamt's precedence cannot regroup it. It also
  reads back with :func:`~stlgan.formula.parse`. rtamt has no Boolean constants, so a formula
  containing ``true``/``false`` cannot be printed in this style (simplify it first).
- ``english``: a plain reading for people (print only).

Canonical ascii layout (documented in docs/formulas.md): binary operators with one space on each
side (``a & b``, ``a | b``, ``a -> b``, ``a U[0,5] b``); ``!`` written against its operand;
``G``/``F`` followed by their interval and one space; a predicate is parenthesised whenever it is
the operand of an operator (``G[0,5] (x > 1)``, ``(x > 1) & (y < 2)``) and bare when it is the whole
formula; an ``&`` inside an ``|`` is parenthesised for readability; any other parenthesis is one
the precedence requires (``!``/``G``/``F`` > ``U`` > ``&`` > ``|`` > ``->``) or one that keeps an
explicit nesting such as ``(a & b) & c``. Numbers use the shortest text that reads back to the same
float (``4``, ``0.41``, ``1e-06``).

With ``width``, a formula whose one-line form is longer than ``width`` characters is laid out with
each operand of its top-level ``&``/``|`` on its own line (continuation lines start with
``  & `` / ``  | ``); ``stlgan fmt`` uses this for files.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from stlgan.errors import StlganError
from stlgan.formula.ast import (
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
    install_printer,
)

__all__ = ["FILE_WIDTH", "STYLES", "file_text", "format_number", "to_string"]

STYLES: tuple[str, ...] = ("ascii", "unicode", "latex", "rtamt", "english")

#: Longest one-line form ``file_text`` keeps on one line (longer ones put each top-level operand on a line).
FILE_WIDTH = 100

#: Styles whose text the parser reads back, so a ``#`` comment block can precede the formula.
_COMMENTED_STYLES = ("ascii", "unicode")

# Binding strength, loosest first. An operand is parenthesised when it binds more loosely than
# its position requires.
_IMPLIES, _OR, _AND, _UNTIL, _PREFIX, _ATOM = range(1, 7)


def format_number(value: float) -> str:
    """The shortest decimal text that reads back to the same float: ``4``, ``0.41``, ``1e-06``.

    Raises:
        ValueError: for NaN or ±inf, which the formula language cannot write.
    """
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot write the non-finite number {value} in a formula")
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text


@dataclass(frozen=True)
class _Style:
    """The spelling of every operator in one output style."""

    true: str
    false: str
    negation: str  # written directly before the operand
    conjunction: str
    disjunction: str
    implication: str
    always: str
    eventually: str
    until: str
    comparisons: dict[str, str]
    interval: Callable[[Interval], str]
    predicate: Callable[[Predicate, _Style], str]
    name: Callable[[str], str] = str
    number: Callable[[float], str] = format_number
    parenthesize_all: bool = False  # rtamt: every operand in parentheses


def _linear(pred: Predicate, style: _Style, *, times: str, add_negative: bool) -> str:
    """``Σ aᵢ·yᵢ op b``: unit coefficients omitted; negative later terms as ``- c*y`` (or ``+ -c*y``)."""
    parts: list[str] = []
    for index, (coef, signal) in enumerate(pred.terms):
        name = style.name(signal)
        if index == 0 or add_negative:
            sign = "" if index == 0 else " + "
            if coef == 1:
                text = name
            elif coef == -1 and not add_negative:
                text = f"-{name}"
            else:
                text = f"{style.number(coef)}{times}{name}"
            parts.append(sign + text)
        else:
            magnitude = abs(coef)
            sign = " - " if coef < 0 else " + "
            parts.append(sign + (name if magnitude == 1 else f"{style.number(magnitude)}{times}{name}"))
    return f"{''.join(parts)} {style.comparisons[pred.op]} {style.number(pred.bound)}"


def _plain_predicate(pred: Predicate, style: _Style) -> str:
    return _linear(pred, style, times="*", add_negative=False)


def _rtamt_predicate(pred: Predicate, style: _Style) -> str:
    # rtamt's parser rejects `a - 0.5*b` and `-a`, but accepts `a + -0.5*b` and `-1*a`.
    return _linear(pred, style, times="*", add_negative=True)


def _latex_predicate(pred: Predicate, style: _Style) -> str:
    return _linear(pred, style, times=r"\,", add_negative=False)


_GREEK = frozenset(
    [
        "alpha",
        "beta",
        "gamma",
        "delta",
        "epsilon",
        "zeta",
        "eta",
        "theta",
        "iota",
        "kappa",
        "lambda",
        "mu",
        "nu",
        "xi",
        "pi",
        "rho",
        "sigma",
        "tau",
        "upsilon",
        "phi",
        "chi",
        "psi",
        "omega",
        "Gamma",
        "Delta",
        "Theta",
        "Lambda",
        "Xi",
        "Pi",
        "Sigma",
        "Upsilon",
        "Phi",
        "Psi",
        "Omega",
    ]
)


def _latex_name(name: str) -> str:
    """``p_y`` → ``p_{y}``, ``d_g1`` → ``d_{g1}``, ``theta`` → ``\\theta``, ``v`` → ``v``.

    A multi-letter name that is not a Greek letter is set upright-italic: ``speed`` → ``\\mathit{speed}``.
    """
    base, _, rest = name.partition("_")
    if base in _GREEK:
        head = "\\" + base
    elif len(base) == 1:
        head = base
    else:
        head = r"\mathit{" + (base or r"\_") + "}"
    if not rest:
        return head
    return f"{head}_{{{_latex_name(rest) if '_' in rest else rest}}}"


def _latex_number(value: float) -> str:
    text = format_number(value)
    if "e" not in text:
        return text
    mantissa, exponent = text.split("e")
    power = f"10^{{{int(exponent)}}}"
    return power if mantissa == "1" else f"{mantissa} \\cdot {power}"


def _bracket(separator: str) -> Callable[[Interval], str]:
    return lambda interval: f"[{interval.start}{separator}{interval.end}]"


_ASCII = _Style(
    true="true",
    false="false",
    negation="!",
    conjunction=" & ",
    disjunction=" | ",
    implication=" -> ",
    always="G",
    eventually="F",
    until="U",
    comparisons={"<": "<", "<=": "<=", ">": ">", ">=": ">="},
    interval=_bracket(","),
    predicate=_plain_predicate,
)
_UNICODE = _Style(
    true="true",
    false="false",
    negation="¬",
    conjunction=" ∧ ",
    disjunction=" ∨ ",
    implication=" → ",
    always="□",
    eventually="◇",
    until="U",
    comparisons={"<": "<", "<=": "≤", ">": ">", ">=": "≥"},
    interval=_bracket(","),
    predicate=_plain_predicate,
)
_RTAMT = _Style(
    true="true",
    false="false",
    negation="not ",
    conjunction=" and ",
    disjunction=" or ",
    implication=" implies ",
    always="always",
    eventually="eventually",
    until="until",
    comparisons={"<": "<", "<=": "<=", ">": ">", ">=": ">="},
    interval=_bracket(":"),
    predicate=_rtamt_predicate,
    parenthesize_all=True,
)
_LATEX = _Style(
    true=r"\top",
    false=r"\bot",
    negation=r"\neg ",
    conjunction=r" \land ",
    disjunction=r" \lor ",
    implication=r" \rightarrow ",
    always=r"\square",
    eventually=r"\lozenge",
    until=r"\mathcal{U}",
    comparisons={"<": "<", "<=": r"\leq", ">": ">", ">=": r"\geq"},
    interval=lambda interval: f"_{{[{interval.start},{interval.end}]}}",
    predicate=_latex_predicate,
    name=_latex_name,
    number=_latex_number,
)
_SYMBOLIC = {"ascii": _ASCII, "unicode": _UNICODE, "rtamt": _RTAMT, "latex": _LATEX}


def to_string(formula: Formula, style: str = "ascii", *, width: int | None = None) -> str:
    """Print a formula.

    Args:
        formula: the formula.
        style: one of :data:`STYLES`.
        width: when given and the one-line form is longer, put each operand of the top-level
            ``&``/``|`` on its own line (not for ``english``).

    Returns:
        The text, without a trailing newline.

    Raises:
        ValueError: an unknown style.
        StlganError: ``rtamt`` style for a formula with ``true``/``false`` (rtamt has no constants).
    """
    if style == "english":
        return _english(formula)
    if style not in _SYMBOLIC:
        raise ValueError(f"unknown style {style!r}; expected one of {', '.join(STYLES)}")
    spec = _SYMBOLIC[style]
    if style == "rtamt" and any(isinstance(node, Const) for node in formula.walk()):
        raise StlganError(
            "rtamt has no Boolean constants, so a formula with 'true' or 'false' cannot be printed "
            "in the rtamt style; absorb them first (stlgan edit --simplify)"
        )
    text, _ = _render(formula, spec)
    if width is None or len(text) <= width or not isinstance(formula, And | Or):
        return text
    joiner = spec.conjunction if isinstance(formula, And) else spec.disjunction
    lines = [_operand(child, _UNTIL, spec) for child in formula.operands]
    return ("\n  " + joiner.lstrip()).join(lines)


def file_text(formula: Formula, style: str = "ascii", comments: list[str] | tuple[str, ...] = ()) -> str:
    """The content of a formula file: the comment lines, the formula, a final newline.

    This is the canonical file form that ``stlgan fmt --check`` compares with: for ``ascii`` and
    ``unicode`` the comment block is kept and a formula longer than :data:`FILE_WIDTH` gets one
    top-level operand per line; other styles print the bare one-line formula.
    """
    if style not in _COMMENTED_STYLES:
        return to_string(formula, style) + "\n"
    header = "".join(line + "\n" for line in comments)
    return header + to_string(formula, style, width=FILE_WIDTH) + "\n"


def _operand(child: Formula, level: int, spec: _Style) -> str:
    """Render ``child`` where the position needs binding strength ``level``; parenthesise if weaker."""
    text, strength = _render(child, spec)
    needs = strength < level or isinstance(child, Predicate) or (spec.parenthesize_all and strength < _ATOM)
    return f"({text})" if needs else text


def _render(formula: Formula, spec: _Style) -> tuple[str, int]:
    """``(text, binding strength)`` of a formula in a symbolic style."""
    match formula:
        case Const(value=value):
            return (spec.true if value else spec.false), _ATOM
        case Predicate():
            return spec.predicate(formula, spec), _ATOM
        case Not(child=child):
            return spec.negation + _operand(child, _PREFIX, spec), _PREFIX
        case Always(child=child, interval=interval):
            return _prefix(spec.always, interval, child, spec), _PREFIX
        case Eventually(child=child, interval=interval):
            return _prefix(spec.eventually, interval, child, spec), _PREFIX
        case Until(left=left, right=right, interval=interval):
            window = spec.interval(interval) if interval is not None else ""
            left_text = _operand(left, _PREFIX, spec)
            right_text = _operand(right, _UNTIL, spec)
            return f"{left_text} {spec.until}{window} {right_text}", _UNTIL
        case And(operands=operands):
            # Operands bind tighter than `&`; a nested And keeps its parentheses (explicit nesting).
            return spec.conjunction.join(_operand(child, _UNTIL, spec) for child in operands), _AND
        case Or(operands=operands):
            # `&` inside `|` is parenthesised for readability (as the paper writes it).
            return spec.disjunction.join(_operand(child, _UNTIL, spec) for child in operands), _OR
        case Implies(left=left, right=right):
            return f"{_operand(left, _OR, spec)}{spec.implication}{_operand(right, _IMPLIES, spec)}", _IMPLIES
        case _:
            raise TypeError(f"not a formula node: {type(formula).__name__}")


def _prefix(symbol: str, interval: Interval | None, child: Formula, spec: _Style) -> str:
    window = spec.interval(interval) if interval is not None else ""
    return f"{symbol}{window} {_operand(child, _PREFIX, spec)}"


# --------------------------------------------------------------------------------------------
# English

_READINGS = {"<": "below", "<=": "at most", ">": "above", ">=": "at least"}


def _english(formula: Formula) -> str:
    """A plain reading: "always between steps 0 and 24, p_y is below 4, and ..."."""
    match formula:
        case Const(value=value):
            return "true" if value else "false"
        case Predicate():
            return _english_predicate(formula, negated=False)
        case Not(child=Predicate() as pred):
            return _english_predicate(pred, negated=True)
        case Not(child=child):
            return f"it is not the case that {_english_operand(child)}"
        case Always(child=child, interval=interval):
            when = _english_window("always", "at every step from now on", interval)
            return f"{when}, {_english_operand(child)}"
        case Eventually(child=child, interval=interval):
            when = _english_window("eventually", "at some step from now on", interval)
            return f"{when}, {_english_operand(child)}"
        case Until(left=left, right=right, interval=interval):
            if interval is None:
                when = "at some step from now on"
            elif interval.start == interval.end:
                when = f"at step {interval.start}"
            else:
                when = f"at some step between {interval.start} and {interval.end}"
            return f"{_english_operand(left)}, until {_english_operand(right)} {when}"
        case And(operands=operands):
            return _english_list(operands, "and")
        case Or(operands=operands):
            return _english_list(operands, "or")
        case Implies(left=left, right=right):
            return f"if {_english_operand(left)}, then {_english_operand(right)}"
        case _:
            raise TypeError(f"not a formula node: {type(formula).__name__}")


def _english_predicate(pred: Predicate, *, negated: bool) -> str:
    expression = _plain_predicate(pred, _ASCII).rsplit(" ", 2)[0]
    verb = "is not" if negated else "is"
    return f"{expression} {verb} {_READINGS[pred.op]} {format_number(pred.bound)}"


def _english_window(word: str, unbounded: str, interval: Interval | None) -> str:
    if interval is None:
        return unbounded
    if interval.start == interval.end:
        return f"at step {interval.start}"
    return f"{word} between steps {interval.start} and {interval.end}"


def _english_operand(child: Formula) -> str:
    text = _english(child)
    compound = isinstance(child, And | Or | Implies | Until)
    return f"({text})" if compound else text


def _english_list(operands: tuple[Formula, ...], word: str) -> str:
    parts = [_english_operand(child) for child in operands]
    return f", {word} ".join(parts)


# str(formula) prints the canonical ascii form (see stlgan.formula.ast.install_printer)
install_printer(to_string)
