"""Whole workflows built from the library's parts, one function each (``stlgan demo`` ...).

A pipeline sits above everything it strings together (data, training, evaluation, plots) and
below the CLI, which only parses its options and prints its typed result.
"""
