"""The bottom layer: argument validation, bounded file input and atomic output, text helpers, package data.

Standard library and NumPy only; every other fts_gym module may import it, it imports none of them.
"""
