"""``python -m stlgan`` runs the command-line interface."""

from stlgan.cli import main

main()
