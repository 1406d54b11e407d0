"""What several commands' handlers share: the shipped models, warnings on stderr, JSON on stdout."""

from __future__ import annotations

import sys
from pathlib import Path


def shipped(scenario: str) -> Path:
    """The shipped model's directory of ``scenario``."""
    from tradespace.model.checkpoint import shipped  # imported when needed: it brings torch

    return shipped(scenario)


def load_model(path, scenario: str):
    """The checkpoint in ``path`` (default: the shipped model of ``scenario``), trained for ``scenario``."""
    from tradespace.model.checkpoint import load

    return load(shipped(scenario) if path is None else path, scenario=scenario)


def warn(messages: list[str], consequence: str = "results are extrapolation") -> None:
    for msg in messages:
        print(f"tradespace: warning: {msg}; {consequence}", file=sys.stderr)


def print_json(obj, **kw) -> int:
    """``obj`` as strict JSON on stdout: a value that does not exist (NaN) is null."""
    from tradespace import jsonio

    sys.stdout.write(jsonio.dumps(obj, **kw) + "\n")
    return 0
