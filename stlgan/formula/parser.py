"""Text → formula: the LALR parser of ``grammar/stl.lark`` and the Transformer that builds the AST.

The grammar ships inside the package (``stlgan.grammar``; in the source tree, the top-level
``grammar/`` folder) and is loaded once, on first use.
Every problem with the text — a stray character, a missing operand, an unclosed parenthesis, a bad
time window — raises :class:`~stlgan.errors.StlSyntaxError` with a 1-based line and column, the
source line with a caret under the column, and what would have been valid there, in words. No
lark exception ever reaches the caller.

Predicates are linear, ``Σ aᵢ·yᵢ ~ b``, and may be written with signals and constants on either
side: the parser moves every signal term to the left and every constant to the right
(``x - 2 > y`` becomes ``x - y > 2``); when the left side holds no signal at all, the two sides are
swapped and the comparison mirrored (``1 < x`` becomes ``x > 1``). A signal written twice in one
predicate has its coefficients added (``x + x > 1`` is ``2*x > 1``). A comparison without any
signal (``0 < 1``) is decided at parse time and becomes ``true`` or ``false``.

Limits (docs/formulas.md, "Limits"): a formula text holds at most :data:`MAX_FORMULA_BYTES`; it
nests at most :data:`~stlgan.formula.ast.MAX_DEPTH` operators inside one another (any number side by
side); a window bound is at most :data:`MAX_WINDOW_STEPS`. The tree is turned into the AST without
recursion, so parsing costs time linear in the text however it is shaped, and a formula over a
limit is refused with a :class:`~stlgan.errors.StlSyntaxError` or :class:`~stlgan.errors.StlganError`.
A leading byte-order mark is ignored, and ``\r\n`` line ends read as ``\n``.

Signal names follow the grammar's ``NAME`` terminal and exclude its keywords;
:func:`signal_name_problem` checks a name against exactly that rule (the data loader uses it, so a
file cannot declare a feature that no formula could name).
"""

from __future__ import annotations

import functools
import math
import re
import sys
from decimal import Decimal, InvalidOperation
from importlib import resources
from pathlib import Path

from lark import Lark, Token, Transformer_NonRecursive, Tree, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken, VisitError

from stlgan.errors import StlganError, StlSyntaxError
from stlgan.formula.ast import (
    FALSE,
    MAX_DEPTH,
    TRUE,
    Always,
    And,
    Eventually,
    Formula,
    FormulaDepthError,
    Implies,
    Interval,
    Not,
    Or,
    Predicate,
    Until,
)

__all__ = [
    "MAX_FORMULA_BYTES",
    "MAX_WINDOW_STEPS",
    "leading_comments",
    "parse",
    "parse_file",
    "read_formula_text",
    "signal_name_problem",
]

#: The largest formula text read or parsed: 2 MiB (about 170,000 conjuncts such as ``(p_y < 4)``).
#: Parsing is linear in the text; the cap bounds its time and memory (docs/formulas.md, "Limits").
MAX_FORMULA_BYTES = 2 * 1024 * 1024

#: The largest window bound, in steps (``G[0,10^18]`` is allowed and means "to the end" of any real
#: trace; a larger bound would not fit the 64-bit integers the evaluators index with).
MAX_WINDOW_STEPS = 10**18

#: How many characters of the offending line an error excerpt shows on each side of the caret.
_EXCERPT_BEFORE, _EXCERPT_AFTER = 60, 40

# Terminal names of the grammar, grouped by what they mean to a person reading an error.
_PREFIX_OPERATORS = frozenset(
    {
        "_BANG",
        "_NOT_UNICODE",
        "_NOT_WORD",
        "_ALWAYS_LETTER",
        "_ALWAYS_UNICODE",
        "_ALWAYS_WORD",
        "_EVENTUALLY_LETTER",
        "_EVENTUALLY_UNICODE",
        "_EVENTUALLY_WORD",
    }
)
_BINARY_OPERATORS = frozenset(
    {
        "_AMP",
        "_AND_UNICODE",
        "_AND_WORD",
        "_BAR",
        "_OR_UNICODE",
        "_OR_WORD",
        "_ARROW",
        "_ARROW_UNICODE",
        "_IMPLIES_WORD",
        "_UNTIL_LETTER",
        "_UNTIL_WORD",
    }
)
_FORMULA_STARTS = _PREFIX_OPERATORS | {"TRUE", "FALSE", "_LPAR"}
_EXPRESSION_STARTS = frozenset({"NAME", "NUMBER", "ADD_OP"})
_COMPARISON_OPS = {"≤": "<=", "≥": ">=", "<=": "<=", ">=": ">=", "<": "<", ">": ">"}
_MIRRORED = {"<": ">", "<=": ">=", ">": "<", ">=": "<="}


_GRAMMAR_FILE = "stl.lark"


def _grammar_text() -> str:
    """The text of the grammar ``stl.lark``, wherever this copy of stlgan keeps it.

    Looked for beside the imported ``stlgan`` package, so the grammar always matches the code:

    1. ``stlgan/grammar/stl.lark``: a wheel (non-editable install), where ``grammar/`` is
       installed as the data package ``stlgan.grammar`` (pyproject.toml);
    2. ``grammar/stl.lark`` beside the ``stlgan/`` folder: the source tree, an editable install,
       or a checkout that shadows an installed wheel (``python -m stlgan`` run from the
       repository root imports the source folder, which has no ``stlgan/grammar``);
    3. the ``stlgan.grammar`` package through importlib.resources (zipped installs).

    Raises:
        StlganError: none of them holds the grammar (a broken installation).
    """
    package_dir = Path(__file__).resolve().parent.parent
    for candidate in (
        package_dir / "grammar" / _GRAMMAR_FILE,
        package_dir.parent / "grammar" / _GRAMMAR_FILE,
    ):
        if candidate.is_file():
            return candidate.read_text(encoding="utf-8")
    try:
        return (resources.files("stlgan.grammar") / _GRAMMAR_FILE).read_text(encoding="utf-8")
    except (ModuleNotFoundError, OSError):
        raise StlganError(
            f"cannot find the formula grammar {_GRAMMAR_FILE}: not in {package_dir / 'grammar'}, "
            f"{package_dir.parent / 'grammar'} or the stlgan.grammar package; reinstall stlgan"
        ) from None


@functools.cache
def _lark() -> Lark:
    """The LALR parser of the grammar (:func:`_grammar_text`), made once per process.

    Its tables come pre-built from :mod:`stlgan.formula.tables` (committed, a few milliseconds to
    load) when they match the grammar and the installed lark; otherwise lark builds them from the
    grammar.
    """
    from stlgan.formula.tables import load_parser

    return load_parser(_grammar_text())


def parse(text: str, *, source: str = "<formula>") -> Formula:
    """Parse the text of one formula.

    Args:
        text: the formula; may span several lines and contain ``#`` comments. A leading
            byte-order mark is ignored.
        source: where the text came from (a file name), used in error messages.

    Returns:
        The formula's frozen AST.

    Raises:
        StlSyntaxError: the text is not a formula, or nests operators deeper than
            :data:`~stlgan.formula.ast.MAX_DEPTH`; the error carries line, column, a caret excerpt
            and what was expected.
        StlganError: the text is longer than :data:`MAX_FORMULA_BYTES` characters.
    """
    if len(text) > MAX_FORMULA_BYTES:
        where = f"{source}: " if source != "<formula>" else ""
        raise StlganError(
            f"{where}the formula is {len(text):,} characters long; at most {MAX_FORMULA_BYTES:,} "
            "are allowed (docs/formulas.md, Limits)"
        )
    text = text.removeprefix("\ufeff")  # a byte-order mark is not part of the formula
    try:
        tree = _lark().parse(text)
    except UnexpectedInput as exc:
        raise _syntax_error(text, exc, source) from None
    try:
        return _ToAst(text, source).transform(tree)
    except VisitError as exc:
        if isinstance(exc.orig_exc, StlSyntaxError):
            raise exc.orig_exc from None
        if isinstance(exc.orig_exc, FormulaDepthError):
            line, column = _position(exc.obj)
            raise _error_at(
                text,
                source,
                line,
                column,
                f"operators nested more than {MAX_DEPTH} deep (from here on)",
                f"at most {MAX_DEPTH} operators inside one another; write a long chain as one "
                "'&' or '|' of its operands",
            ) from None
        raise


def _position(tree: Tree) -> tuple[int, int]:
    """Where a parse tree starts: its position meta (which counts the operator tokens the tree
    leaves out), else its leftmost token (found iteratively: the tree may be deep)."""
    meta = getattr(tree, "meta", None)
    if meta is not None and not getattr(meta, "empty", True):
        return meta.line, meta.column
    stack: list[Tree | Token | None] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, Token):
            return node.line or 1, node.column or 1
        if isinstance(node, Tree):
            stack.extend(reversed(node.children))
    return 1, 1


def parse_file(path: str | Path) -> Formula:
    """Parse the formula in a ``.stl`` file; ``"-"`` reads standard input.

    Raises:
        StlSyntaxError: the file's text is not a formula.
        StlganError: the file cannot be read (missing, a folder, not UTF-8 text, larger than
            :data:`MAX_FORMULA_BYTES`, standard input closed).
    """
    text, source = read_formula_text(path)
    return parse(text, source=source)


def read_formula_text(path: str | Path) -> tuple[str, str]:
    """The text of a formula file (``"-"``: standard input) and its name for error messages.

    The text is returned exactly as stored (a byte-order mark and ``\r\n`` line ends kept, so
    ``stlgan fmt --check`` can see them); :func:`parse` ignores both. At most
    :data:`MAX_FORMULA_BYTES` are read, so ``/dev/zero`` or an endless pipe is refused, not
    read until memory runs out.

    Raises:
        StlganError: the file cannot be read (missing, a folder, not UTF-8 text, too large,
            standard input closed).
    """
    limit = MAX_FORMULA_BYTES
    if str(path) == "-":
        source = "<stdin>"
        stream = sys.stdin
        if stream is None or getattr(stream, "closed", False):
            raise StlganError("standard input is closed; give a formula file instead of '-'")
        binary = getattr(stream, "buffer", None)
        try:
            data: bytes | str = binary.read(limit + 1) if binary is not None else stream.read(limit + 1)
        except UnicodeDecodeError as exc:
            raise StlganError(f"standard input is not UTF-8 text (byte {exc.start})") from None
        except (OSError, ValueError) as exc:
            reason = getattr(exc, "strerror", None) or exc
            raise StlganError(f"cannot read standard input: {reason}") from None
    else:
        source = str(path)
        try:
            with open(path, "rb") as handle:
                data = handle.read(limit + 1)
        except FileNotFoundError:
            raise StlganError(f"formula file not found: {path}") from None
        except IsADirectoryError:
            raise StlganError(f"formula path is a folder, not a file: {path}") from None
        except OSError as exc:
            raise StlganError(f"cannot read formula file {path}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise StlganError(
            f"{source}: larger than {limit:,} bytes, the most a formula may hold (docs/formulas.md, Limits)"
        )
    if isinstance(data, str):
        return data, source
    try:
        return data.decode("utf-8"), source
    except UnicodeDecodeError as exc:
        what = "standard input is" if source == "<stdin>" else f"formula file {path} is"
        raise StlganError(f"{what} not UTF-8 text (byte {exc.start})") from None


def leading_comments(text: str) -> list[str]:
    """The comment block at the top of a formula file: the lines before the formula's first line
    that are blank or start with ``#`` (trailing whitespace removed). ``stlgan fmt``/``edit`` keep it.
    """
    lines: list[str] = []
    for line in text.removeprefix("\ufeff").splitlines():
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            break
        lines.append(line.rstrip())
    return lines


def signal_name_problem(name: object) -> str | None:
    """Why ``name`` cannot be a signal name in a formula, in words; None when it can.

    The rule is the grammar's own: ``name`` must match its ``NAME`` terminal and must not be one of
    its keywords (``and``, ``G``, ``true``, ... : the string terminals that ``NAME`` would match).
    Both are read from the loaded grammar, so this check and the parser cannot disagree.
    """
    pattern, keywords = _identifier_rule()
    if not isinstance(name, str):
        return f"{name!r} is not a string"
    if name in keywords:
        return f"'{name}' is a keyword of the formula language ({', '.join(sorted(keywords))})"
    if not pattern.fullmatch(name):
        shown = _shorten(name) if name.isprintable() else ascii(_shorten(name))[1:-1]
        return f"'{shown}' is not a name a formula can use (names match {pattern.pattern})"
    return None


@functools.cache
def _identifier_rule() -> tuple[re.Pattern[str], frozenset[str]]:
    """The grammar's ``NAME`` pattern and its keywords: the string terminals ``NAME`` would match."""
    terminals = {terminal.name: terminal.pattern for terminal in _lark().terminals}
    name = re.compile(terminals["NAME"].to_regexp())
    keywords = frozenset(
        pattern.value
        for pattern in terminals.values()
        if pattern.type == "str" and name.fullmatch(pattern.value)
    )
    return name, keywords


# --------------------------------------------------------------------------------------------
# Tree → AST


@v_args(inline=True)
class _ToAst(Transformer_NonRecursive):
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
            raise self._error(token, f"the number {_shorten(token)} is too large", "a finite number")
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
            shown = _shorten(text)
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
        return _error_at(self._text, self._source, token.line or 1, token.column or 1, message, expected)


def _compare(left: float, op: str, right: float) -> bool:
    return {"<": left < right, "<=": left <= right, ">": left > right, ">=": left >= right}[op]


# --------------------------------------------------------------------------------------------
# Errors: lark's exceptions → one message in words


def _error_at(
    text: str, source: str, line: int, column: int, message: str, expected: str = ""
) -> StlSyntaxError:
    """The error for ``line``/``column`` (1-based, counted as lark counts: lines end at ``\n``).

    The excerpt is the offending line with a caret under the column, cut to a window of
    characters around the caret (a 50 MB one-line file gives a short excerpt, not 100 MB), tabs
    and other unprintable characters shown as one character each so the caret stays aligned.
    """
    line_start, current = 0, 1
    while current < line:  # find the line without splitting the whole text
        found = text.find("\n", line_start)
        if found < 0:
            break  # the text has fewer lines than asked: point at its last line
        line_start, current = found + 1, current + 1
    line = current
    line_end = text.find("\n", line_start)
    source_line = text[line_start : len(text) if line_end < 0 else line_end].removesuffix("\r")
    column = max(1, min(column, len(source_line) + 1))
    first = max(0, column - 1 - _EXCERPT_BEFORE)
    last = min(len(source_line), column - 1 + _EXCERPT_AFTER)
    shown = "".join(
        char if char.isprintable() else " " if char == "\t" else "?" for char in source_line[first:last]
    )
    lead, tail = ("…" if first > 0 else ""), ("…" if last < len(source_line) else "")
    excerpt = f"  {lead}{shown}{tail}\n  {' ' * (len(lead) + column - 1 - first)}^"
    if expected:
        message = f"{message}; expected {expected}"
    if source != "<formula>":
        message = f"{source}: {message}"
    return StlSyntaxError(message, line=line, column=column, excerpt=excerpt, expected=expected)


def _shorten(text: str, limit: int = 40) -> str:
    """``text`` cut to ``limit`` characters (``…`` marks the cut), for quoting input in a message."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _tokens_before(text: str, position: int) -> list[Token]:
    """The tokens that start before ``position`` (the lexer stops quietly at a bad character)."""
    tokens: list[Token] = []
    try:
        for token in _lark().lex(text):
            if token.start_pos is not None and token.start_pos >= position:
                break
            tokens.append(token)
    except UnexpectedInput:
        pass
    return tokens


def _unclosed_parenthesis(tokens: list[Token]) -> Token | None:
    stack: list[Token] = []
    for token in tokens:
        if token.type == "_LPAR":
            stack.append(token)
        elif token.type == "_RPAR" and stack:
            stack.pop()
    return stack[-1] if stack else None


def _syntax_error(text: str, exc: UnexpectedInput, source: str) -> StlSyntaxError:
    """Translate a lark exception into one StlSyntaxError that says what was expected, in words."""
    if isinstance(exc, UnexpectedCharacters):
        char = text[exc.pos_in_stream or 0]
        if char == "=":
            return _error_at(
                text, source, exc.line, exc.column, "'=' is not a comparison", "one of <, <=, >, >="
            )
        return _error_at(text, source, exc.line, exc.column, f"unknown character {char!r}")
    if not isinstance(exc, UnexpectedToken):  # the LALR parser reports the end as a $END token
        return _error_at(text, source, exc.line or 1, exc.column or 1, "not a formula")

    token: Token = exc.token
    try:  # the exact set of tokens the parser state accepts (exc.expected is the lexer's wider set)
        expected = set(exc.interactive_parser.accepts())
    except Exception:  # pragma: no cover - older lark without an interactive parser
        expected = set(exc.expected)
    at_end = token.type == "$END"
    before = _tokens_before(text, len(text) if at_end else (token.start_pos or 0))
    previous = before[-1] if before else None
    if at_end and previous is None:
        return _error_at(text, source, 1, 1, "empty input", "a formula")
    if at_end and previous is not None:
        line, column = previous.end_line or 1, previous.end_column or 1
    else:
        line, column = token.line or 1, token.column or 1

    found = "the end of the formula" if at_end else f"'{_shorten(token)}'"
    after = f" after '{_shorten(previous)}'" if previous is not None else ""
    operators = "an operator (&, |, ->, U)"

    def error(message: str, what: str = "") -> StlSyntaxError:
        return _error_at(text, source, line, column, message, what)

    if token.type == "_RPAR" and "_RPAR" not in expected and _unclosed_parenthesis(before) is None:
        return error("unbalanced ')': there is no '(' to close")
    if previous is not None and previous.type in ("LSQB", "INTERVAL_SEP"):
        return error(f"found {found} in the interval", "a whole number of steps")
    if expected == {"RSQB"}:
        return error(f"found {found} in the interval", "']' to close the interval")
    if "INTERVAL_SEP" in expected:
        return error(f"found {found} in the interval", "',' or ':' between the interval bounds")
    if expected & _FORMULA_STARTS:
        if previous is None:
            return error(f"found {found} at the start", "a formula")
        return error(f"found {found}{after}", "a formula")
    if expected <= _EXPRESSION_STARTS:
        return error(f"found {found}{after}", "a signal or a number")
    if token.type == "NAME" and "STAR" in expected:
        if "COMPARISON" in expected:
            return error(f"found {found}{after}", "'*' between the coefficient and the signal, as in 2*x")
        return error(f"found {found}{after}", f"'*' (as in 2*x) or {operators}")
    if "COMPARISON" in expected:
        hint = "; write the coefficient before the signal, as in 2*x" if token.type == "STAR" else ""
        return error(f"found {found}{after}", f"a comparison (<, <=, >, >=) to make a predicate{hint}")
    if at_end and "_RPAR" in expected:
        opened = _unclosed_parenthesis(before)
        where = f" opened at line {opened.line}, column {opened.column}" if opened is not None else ""
        return error("the formula ends early", f"')' to close the '('{where}")
    if token.type == "LSQB":
        return error(f"found {found}{after}", "an interval only right after G, F or U, as in G[0,24] (x > 1)")
    if token.type == "RSQB":
        return error(f"found {found}{after}: there is no interval to close")
    if "_RPAR" in expected:
        return error(f"found {found} after a complete formula", f"{operators} or ')'")
    return error(f"found {found} after a complete formula", f"{operators} or the end of the formula")
