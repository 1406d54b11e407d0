"""``python -m tradespace.cli``: the ``tradespace`` command."""

from tradespace.cli import entry

if (
    __name__ == "__main__"
):  # pragma: no cover - imported, as pkgutil.walk_packages does, it runs nothing
    entry()
