"""The package's layout: imports follow the data flow, modules stay small, every
equinox Module is abstract or final, and every imported package is declared."""

from __future__ import annotations

import ast
import inspect
import sys
import tomllib
from pathlib import Path

import equinox as eqx

import stickslip_jax

PACKAGE = Path(stickslip_jax.__file__).parent
ROOT = PACKAGE.parent
#: The data flow: a layer imports only from the layers before it (and itself).
LAYERS = ("models", "numerics", "monitors", "indicators", "sweep", "io", "api", "plotting")
MAX_LINES = 420


def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _imported(path: Path) -> set[str]:
    """Top-level names of the package's own subpackages that ``path`` imports."""
    tree = ast.parse(path.read_text())
    rel = path.relative_to(PACKAGE).parts
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(rel[:-1])[: len(rel) - node.level]
                parts = [*base, *(node.module.split(".") if node.module else [])]
                if not parts:  # ``from .. import x``: the package itself
                    parts = [alias.name for alias in node.names]
            elif node.module and node.module.startswith("stickslip_jax."):
                parts = node.module.split(".")[1:]
            else:
                continue
            out.add(parts[0])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("stickslip_jax."):
                    out.add(alias.name.split(".")[1])
    return out


def test_imports_follow_the_data_flow():
    bad = []
    for path in _modules():
        layer = path.relative_to(PACKAGE).parts[0]
        if layer not in LAYERS:
            continue
        allowed = set(LAYERS[: LAYERS.index(layer) + 1]) | {"__version__"}
        if layer == "plotting":  # takes Datasets only
            allowed = {"plotting"}
        wrong = {m for m in _imported(path) if m in (*LAYERS, "testing") and m not in allowed}
        if wrong:
            bad.append(f"{path.relative_to(ROOT)} imports {sorted(wrong)}")
    assert not bad, "\n".join(bad)


def test_the_reference_shares_no_code_with_the_solver():
    for path in (PACKAGE / "testing").glob("*.py"):
        wrong = _imported(path) - {"testing", "models"}
        assert not wrong, f"{path.name} imports {sorted(wrong)}"


def test_modules_are_small():
    big = [
        f"{p.relative_to(ROOT)}: {n}"
        for p in _modules()
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    ]
    assert not big, big


def test_modules_are_abstract_or_final():
    """A Module that the package subclasses is named ``Abstract...``."""
    classes = []
    for name, mod in list(sys.modules.items()):
        if name == "stickslip_jax" or name.startswith("stickslip_jax."):
            for _, obj in inspect.getmembers(mod, inspect.isclass):
                if issubclass(obj, eqx.Module) and obj.__module__.startswith("stickslip_jax"):
                    classes.append(obj)
    assert len(classes) > 20
    for cls in set(classes):
        subclassed = [c for c in classes if c is not cls and cls in c.__mro__[1:]]
        if subclassed:
            assert cls.__name__.startswith("Abstract"), (cls, subclassed)


def test_abstract_attributes_are_abstract():
    """``eqx.AbstractVar``/``AbstractClassVar`` need real annotations: stringified ones
    (``from __future__ import annotations``) become plain dataclass fields, so a
    subclass that forgets one gets "missing argument" and one that sets a plain class
    attribute is refused."""
    bad = []
    for path in _modules():
        source = path.read_text()
        if "AbstractVar[" in source or "AbstractClassVar[" in source:
            if "from __future__ import annotations" in source:
                bad.append(str(path.relative_to(ROOT)))
    assert not bad, bad
    from stickslip_jax import indicators, models, numerics

    assert models.AbstractFriction.__abstractclassvars__ == {"parameter_info"}
    assert models.AbstractBeltSystem.__abstractclassvars__ == {"parameter_info"}
    assert models.AbstractForce.__abstractclassvars__ == {"parameter_info"}
    assert indicators.AbstractIndicator.__abstractclassvars__ == {"name", "uses_twin"}
    assert numerics.AbstractWrappingSolver.__abstractvars__ == {"solver"}


def _names(requirements) -> set[str]:
    return {
        d.split(">")[0].split("=")[0].split("[")[0].strip().lower().replace("-", "_")
        for d in requirements
    }


def _imports(tree: ast.AST) -> tuple[set[str], set[str]]:
    """Top-level packages imported at module level, and inside functions."""
    top, lazy = set(), set()

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            names = set()
            if isinstance(child, ast.Import):
                names = {a.name.split(".")[0] for a in child.names}
            elif isinstance(child, ast.ImportFrom) and not child.level and child.module:
                names = {child.module.split(".")[0]}
            (lazy if inner else top).update(names)
            visit(child, inner)

    visit(tree, False)
    return top, lazy


def test_every_imported_package_is_declared():
    """Core dependencies may be imported anywhere; the optional extras (zarr, Dask)
    only inside functions, so that the default install imports without them."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = _names(project["dependencies"]) | {"netcdf4"}
    extras = project["optional-dependencies"]
    optional = set().union(*(_names(v) for k, v in extras.items() if k not in ("test", "bench")))
    assert {"zarr", "dask", "distributed", "cloudpickle"} <= optional | {"distributed"}
    optional |= {"distributed"}  # the module of dask[distributed]
    top, lazy = set(), set()
    for path in _modules():
        t, la = _imports(ast.parse(path.read_text()))
        top |= t
        lazy |= la
    std = set(sys.stdlib_module_names) | {"stickslip_jax"}
    missing = {m for m in (top | lazy) - std if m.lower() not in declared | optional}
    assert not missing, f"imported but not declared in pyproject.toml: {sorted(missing)}"
    eager = {m for m in top - std if m.lower() in optional - declared}
    assert not eager, f"optional packages imported at module level: {sorted(eager)}"


def test_no_reads_of_diffrax_privates():
    for path in _modules():
        assert "._value" not in path.read_text(), path


def test_the_docs_name_modules_and_objects_that_exist():
    """Every ``stickslip_jax.x.y`` the README, the benchmarks' README and the notebooks
    name can be imported (notebook 03 named a module that had moved)."""
    import importlib
    import re

    files = [ROOT / "README.md", ROOT / "benchmarks" / "README.md"]
    files += [*sorted((ROOT / "notebooks").glob("*.ipynb")), ROOT / "notebooks" / "README.md"]
    missing = []
    for path in files:
        for name in set(re.findall(r"\bstickslip_jax(?:\.[A-Za-z_]\w*)+", path.read_text())):
            parts = name.split(".")
            for i in range(len(parts), 0, -1):
                try:
                    obj = importlib.import_module(".".join(parts[:i]))
                    break
                except ImportError:
                    continue
            try:
                for attr in parts[i:]:
                    obj = getattr(obj, attr)
            except AttributeError:
                missing.append((path.name, name))
    assert not missing, missing
