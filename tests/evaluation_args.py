"""The small LEO evaluation the tests share (conftest's ``leo_run``) and resume: one list of
options, so the fixture and the tests that extend its run ask for the same checks."""

SMALL = [
    "--workers",
    "1",
    "--quiet",
    "--monte-carlo",
    "1",
    "--nonlinear",
    "1",
    "--mc-samples",
    "2000",
]
"""One worker, one Monte Carlo check at 2,000 samples (tests/test_scp.py holds the chance
constraint at 20,000) and one nonlinear check."""
