"""Text → formula: :func:`parse`, :func:`parse_file` and the reading of formula files.

The work is shared by three modules beside this one: :mod:`stlgan.formula.grammar` (the grammar
``grammar/stl.lark``, shipped inside the package as ``stlgan.grammar`` and loaded once, on first
use, and its LALR parser), :mod:`stlgan.formula.to_ast` (the Transformer that builds the AST) and
:mod:`stlgan.formula.syntax_errors` (lark's exceptions turned into messages in words).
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

import sys
from pathlib import Path

from lark import Token, Tree
from lark.exceptions import UnexpectedInput, VisitError

from stlgan.errors import StlganError, StlSyntaxError
from stlgan.formula.ast import MAX_DEPTH, Formula, FormulaDepthError
from stlgan.formula.grammar import lark_parser, signal_name_problem
from stlgan.formula.syntax_errors import error_at, syntax_error
from stlgan.formula.to_ast import MAX_WINDOW_STEPS, ToAst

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
        tree = lark_parser().parse(text)
    except UnexpectedInput as exc:
        raise syntax_error(lark_parser(), text, exc, source) from None
    try:
        formula: Formula = ToAst(text, source).transform(tree)
        return formula
    except VisitError as exc:
        if isinstance(exc.orig_exc, StlSyntaxError):
            raise exc.orig_exc from None
        if isinstance(exc.orig_exc, FormulaDepthError):
            line, column = _position(exc.obj)
            raise error_at(
                text,
                source,
                line,
                column,
                f"operators nested more than {MAX_DEPTH} deep (from here on)",
                f"at most {MAX_DEPTH} operators inside one another; write a long chain as one "
                "'&' or '|' of its operands",
            ) from None
        raise


def _position(tree: Tree[Token] | Token) -> tuple[int, int]:
    """Where a parse tree starts: its position meta (which counts the operator tokens the tree
    leaves out), else its leftmost token (found iteratively: the tree may be deep)."""
    meta = getattr(tree, "meta", None)
    if meta is not None and not getattr(meta, "empty", True):
        return meta.line, meta.column
    stack: list[Tree[Token] | Token | None] = [tree]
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
