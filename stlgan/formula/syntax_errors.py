"""Syntax errors in words: lark's exceptions → one :class:`~stlgan.errors.StlSyntaxError`.

:func:`syntax_error` reads the parser state at the error (the tokens it would accept, the tokens
before it) and says what was found and what would have been valid there, in words ("found ')'
after '&'; expected a formula"). :func:`error_at` builds the error for a line and column: the
message, and an excerpt of the source line with a caret under the column.
"""

from __future__ import annotations

from lark import Lark, Token
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from stlgan.errors import StlSyntaxError

__all__ = ["error_at", "shorten", "syntax_error"]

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


def error_at(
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


def shorten(text: str, limit: int = 40) -> str:
    """``text`` cut to ``limit`` characters (``…`` marks the cut), for quoting input in a message."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _tokens_before(parser: Lark, text: str, position: int) -> list[Token]:
    """The tokens that start before ``position`` (the lexer stops quietly at a bad character)."""
    tokens: list[Token] = []
    try:
        for token in parser.lex(text):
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


def syntax_error(parser: Lark, text: str, exc: UnexpectedInput, source: str) -> StlSyntaxError:
    """Translate a lark exception of ``parser`` on ``text`` into one StlSyntaxError that says what
    was expected, in words (``parser`` re-lexes the text to find the tokens before the error)."""
    if isinstance(exc, UnexpectedCharacters):
        char = text[exc.pos_in_stream or 0]
        if char == "=":
            return error_at(
                text, source, exc.line, exc.column, "'=' is not a comparison", "one of <, <=, >, >="
            )
        return error_at(text, source, exc.line, exc.column, f"unknown character {char!r}")
    if not isinstance(exc, UnexpectedToken):  # the LALR parser reports the end as a $END token
        return error_at(text, source, exc.line or 1, exc.column or 1, "not a formula")

    token: Token = exc.token
    try:  # the exact set of tokens the parser state accepts (exc.expected is the lexer's wider set)
        expected = set(exc.interactive_parser.accepts())  # type: ignore[no-untyped-call]  # untyped in lark
    except Exception:  # pragma: no cover - older lark without an interactive parser
        expected = set(exc.expected)
    at_end = token.type == "$END"
    before = _tokens_before(parser, text, len(text) if at_end else (token.start_pos or 0))
    previous = before[-1] if before else None
    if at_end and previous is None:
        return error_at(text, source, 1, 1, "empty input", "a formula")
    if at_end and previous is not None:
        line, column = previous.end_line or 1, previous.end_column or 1
    else:
        line, column = token.line or 1, token.column or 1

    found = "the end of the formula" if at_end else f"'{shorten(token)}'"
    after = f" after '{shorten(previous)}'" if previous is not None else ""
    operators = "an operator (&, |, ->, U)"

    def error(message: str, what: str = "") -> StlSyntaxError:
        return error_at(text, source, line, column, message, what)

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
