"""Numpy forms that exist only so that the tests can check a compiled loop (or the package's own
composition of it) against them, term by term: each module names the loops it is the reference of."""
