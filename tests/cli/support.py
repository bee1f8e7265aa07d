"""Helpers shared by the CLI tests (not a test module)."""

from __future__ import annotations

from stlgan.cli.app import main


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """``stlgan ARGS`` in-process through the real entry point: (exit code, stdout, stderr)."""
    capsys.readouterr()
    try:
        main(list(args))
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err
