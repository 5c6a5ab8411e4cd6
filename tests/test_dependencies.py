"""Dependencies run one way: protocol <- runtime <- sim_devices, gateway; the CLI and the simulators stay at the edges.

Every module of the four packages is parsed with `ast`, so imports inside functions, under
``TYPE_CHECKING`` and through ``importlib.import_module("...")`` count as much as top-level ones.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from protocol.errors import CellError

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("protocol", "runtime", "sim_devices", "gateway")

#: The only gateway modules that may import the simulators: the composition with them, and the demo.
SIM_COMPOSITION = frozenset({"gateway.simulated_cell", "gateway.demo"})
#: Besides the CLI itself, only the `python -m gateway` entry point imports it (the console
#: script `gateway.cli.main:main` is declared in pyproject.toml).
CLI_ENTRY_POINTS = {"gateway.__main__"}


@dataclass(frozen=True)
class Import:
    """One import statement (or import_module call) in one module."""

    module: str  #: the importing module
    target: str  #: the imported module (or module.name for `from module import name`)
    where: str  #: path:line, for the failure message


def module_name(path: Path) -> str:
    """Dotted module name of a file under ROOT (a package's __init__.py is the package)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute name of a relative `from ... import` target."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _literal_prefix(node: ast.expr) -> str | None:
    """The constant text of a string literal, or the constant start of an f-string."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
        return str(node.values[0].value)
    return None


def imports_in(source: str, module: str, is_package: bool = False, filename: str = "<string>") -> list[Import]:
    """Every import in one module's source, wherever it stands."""
    found: list[Import] = []
    for node in ast.walk(ast.parse(source, filename)):
        where = f"{filename}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.Import):
            found += [Import(module, alias.name, where) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, is_package, node.level, node.module)
            found.append(Import(module, target, where))
            # `from gateway import cli` imports gateway.cli
            found += [Import(module, f"{target}.{alias.name}", where) for alias in node.names if alias.name != "*"]
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            text = _literal_prefix(node.args[0]) if name in ("import_module", "__import__") else None
            if text:
                found.append(Import(module, text, where))
    return found


def all_imports() -> list[Import]:
    """The imports of every module of the four packages."""
    return [imp for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))
            for imp in imports_in(path.read_text(encoding="utf-8"), module_name(path), path.name == "__init__.py",
                                  str(path.relative_to(ROOT)))]


ALL_IMPORTS = all_imports()


def within(name: str, package: str) -> bool:
    """True when module `name` is `package` or inside it."""
    return name == package or name.startswith(package + ".")


def layer_violations(imports: list[Import], importer: str, forbidden: tuple[str, ...],
                     allowed: frozenset[str] = frozenset()) -> list[str]:
    """Imports by modules of package `importer` (except `allowed` ones) of anything in `forbidden`."""
    return [f"{imp.where}: {imp.module} imports {imp.target}" for imp in imports
            if within(imp.module, importer) and imp.module not in allowed
            and any(within(imp.target, f) for f in forbidden)]


def cli_violations(imports: list[Import]) -> list[str]:
    """Imports of gateway.cli from outside it, other than by the entry points."""
    return [f"{imp.where}: {imp.module} imports {imp.target}" for imp in imports
            if within(imp.target, "gateway.cli") and not within(imp.module, "gateway.cli")
            and imp.module not in CLI_ENTRY_POINTS]


def simulator_violations(imports: list[Import]) -> list[str]:
    """Imports of sim_devices by gateway modules other than the simulated-cell composition and the demo."""
    return layer_violations(imports, "gateway", ("sim_devices",), SIM_COMPOSITION)


def test_the_scan_sees_function_local_and_dynamic_imports():
    found = {(imp.module, imp.target) for imp in ALL_IMPORTS}
    assert ("gateway.cell", "gateway.simulated_cell") in found  # lazy, inside build_cell
    assert ("gateway.cli.main", "gateway.cli.") in found  # importlib.import_module(f"gateway.cli.{name}")
    assert ("sim_devices.tracker", "sim_devices.tracker.slave") in found  # a package's __init__


@pytest.mark.parametrize(("package", "forbidden"), [
    ("protocol", ("gateway", "runtime", "sim_devices")),
    ("runtime", ("gateway", "sim_devices")),
    ("sim_devices", ("gateway",)),
])
def test_lower_layers_import_nothing_above_them(package, forbidden):
    assert layer_violations(ALL_IMPORTS, package, forbidden) == []


def test_only_the_entry_points_import_the_cli():
    assert cli_violations(ALL_IMPORTS) == []


def test_only_the_simulated_cell_and_the_demo_import_the_simulators():
    assert simulator_violations(ALL_IMPORTS) == []


@pytest.mark.parametrize(("module", "source", "check"), [
    ("gateway.plant_bus", "def f():\n    from gateway.cli.common import to_jsonable\n", cli_violations),
    ("gateway.cycles.evaluate", "from gateway import cli\n", cli_violations),
    ("gateway.cell", "def f():\n    import sim_devices.world\n", simulator_violations),
    ("gateway.cell", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from sim_devices import world\n",
     simulator_violations),
    ("sim_devices.robot.robot", "def f():\n    from gateway.robot.pose import KukaPose\n",
     lambda imports: layer_violations(imports, "sim_devices", ("gateway",))),
    ("runtime.clock", "import importlib\nimportlib.import_module('sim_devices.world')\n",
     lambda imports: layer_violations(imports, "runtime", ("gateway", "sim_devices"))),
    ("protocol.rotation", "from runtime.errors import ConfigError\n",
     lambda imports: layer_violations(imports, "protocol", ("gateway", "runtime", "sim_devices"))),
    ("protocol.profile", "from ..runtime import clock\n",
     lambda imports: layer_violations(imports, "protocol", ("gateway", "runtime", "sim_devices"))),
])
def test_a_violating_import_is_caught(module, source, check):
    added = imports_in(source, module, filename=f"{module}.py")
    assert check(ALL_IMPORTS + added) != []


def _modules() -> list[str]:
    names = []
    for package_name in PACKAGES:
        package = importlib.import_module(package_name)
        names.append(package_name)
        names += [info.name for info in pkgutil.walk_packages(package.__path__, prefix=f"{package_name}.")
                  if not info.name.endswith("__main__")]
    return names


def test_every_deliberate_error_derives_from_the_one_root():
    strays = []
    for name in _modules():
        module = importlib.import_module(name)
        for value in vars(module).values():
            if (inspect.isclass(value) and issubclass(value, BaseException) and value.__module__ == name
                    and not issubclass(value, CellError)):
                strays.append(f"{name}.{value.__name__}")
    assert strays == []
