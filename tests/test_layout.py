"""The package layout (docs/architecture.md): dependencies point one way, one error base."""

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

import tradespace
from tradespace.errors import TradespaceError

SRC = Path(tradespace.__file__).parent
# Layers from the bottom up: a module may import only from its own layer or the ones before it.
LAYERS = [
    "errors",
    "constants",
    "jit",
    "fidelity",
    "jsonio",
    "atomic",
    "plotting",
    "parallel",
    "orbits",
    "orbit_loops",
    "shortperiod",
    "roe",
    "dynamics",
    "meanj2_loops",
    "meanj2_jacobians",
    "meanj2",
    "flight_loops",
    "flight",
    "scenarios",
    "verification",
    "optimize",
    "dataset",
    "model",
    "mission",
    "evaluation",
    "cli",
]


def _layer(module: str) -> int:
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 else -1


def _runtime_imports(tree: ast.AST):
    """tradespace modules imported anywhere in ``tree`` (functions included), except under ``if TYPE_CHECKING:``."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            skip.update(id(n) for n in ast.walk(node))
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.module.startswith("tradespace")
        ):
            yield from (
                [f"tradespace.{a.name}" for a in node.names]
                if node.module == "tradespace"
                else [node.module]
            )
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("tradespace."))


def test_every_module_is_in_a_layer_and_imports_nothing_above_it():
    upward = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).with_suffix("").parts
        if rel == ("__init__",):
            continue
        module = "tradespace." + ".".join(p for p in rel if p != "__init__")
        own = _layer(module)  # raises if a new top-level module was not placed in LAYERS
        for target in _runtime_imports(ast.parse(path.read_text(encoding="utf-8"))):
            if target.split(".")[1] in LAYERS and _layer(target) > own:
                upward.append(f"{module} imports {target}")
    assert not upward, upward


def test_every_error_class_derives_from_the_package_base():
    errors = []
    for info in pkgutil.walk_packages(tradespace.__path__, "tradespace."):
        mod = importlib.import_module(info.name)
        for name, obj in inspect.getmembers(mod, inspect.isclass):
            if (
                obj.__module__ == mod.__name__
                and issubclass(obj, Exception)
                and not name.startswith("_")
            ):
                errors.append(obj)
    assert len(errors) >= 7, [
        e.__name__ for e in errors
    ]  # Cli, Catalog, Checkpoint, Dataset, Evaluation, ...
    assert all(issubclass(e, TradespaceError) for e in errors), [
        e.__name__ for e in errors if not issubclass(e, TradespaceError)
    ]
