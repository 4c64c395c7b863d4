"""The layers of docs/architecture.md ("Layers"), checked on the source by its imports.

An AST walk over every module of the checkout's ``formation/`` (the core),
``plugins/`` (``formation.plugins``) and ``cli/`` (``formation.cli``): every
import counts, at the top of a module or inside a function, absolute or
relative. Each violation is reported as ``module imports target (layer X ->
layer Y)``.

The rules, as the document states them:

- the core imports neither the plug-ins nor the command line;
- no layer imports a higher one (the order is :data:`LAYERS`, lowest first;
  a module may import its own layer and any lower one);
- a plug-in module imports only the public contracts (:data:`CONTRACTS`) of the toolkit
  (within ``plugins/`` a module may import the package's own helpers, such as its kernels);
- a command of the command line imports no other command: what two commands
  share lives in ``cli/common.py`` (or the other shared helpers).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent

#: checkout directory -> the package it is installed as
PACKAGES = {"formation": "formation", "plugins": "formation.plugins", "cli": "formation.cli"}

#: The layers, lowest first, each with the modules of ``formation/`` it holds (a package name
#: covers its submodules). Keep in step with the "Layers" table of docs/architecture.md.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("errors", "suggest", "yamlio", "frozen", "notices", "output")),
    ("contracts", ("params", "interfaces", "optimiser", "kernels")),
    ("engine", ("engine", "fast")),
    ("registry", ("registry",)),
    ("scenario", ("scenario",)),
    ("execution", ("execution",)),
    ("api", ("api", "robust", "studies", "runs", "analysis", "figures", "testing", "flight", "__init__")),
    ("plugins", ("plugins",)),
    ("cli", ("cli",)),
]

#: What a plug-in module may import of the toolkit: the public contracts.
CONTRACTS = ("formation.interfaces", "formation.params", "formation.optimiser", "formation.kernels",
             "formation.errors")

#: The command line's shared helpers (``formation.cli.<name>``): any command may import them.
CLI_SHARED = ("common", "progress", "validation", "run_files", "command_record")

#: Modules that are part of one command (``module -> command module``), not commands themselves.
CLI_PARTS = {"plugins_json": "plugins_cmd"}

#: Modules whose imports are not checked yet, each with the issue that removes the entry
#: (a package name covers its submodules).
ALLOWED_MODULES: dict[str, str] = {}

#: Known single violations: (importer, target, why). Each must still match an import.
ALLOWED: list[tuple[str, str, str]] = []


# -- the import graph ---------------------------------------------------------------------

def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = [PACKAGES[rel.parts[0]], *rel.parts[1:]]
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def sources() -> dict[str, Path]:
    found = {}
    for top in PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            if "__pycache__" not in path.parts:
                found[module_name(path)] = path
    return found


MODULES = sources()


def _known(name: str) -> str:
    """The longest prefix of ``name`` that is a module or package of the checkout."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        candidate = ".".join(parts[:k])
        if candidate in MODULES:
            return candidate
    return name


def imports(module: str) -> list[tuple[str, int]]:
    """``(target module, line)`` of every toolkit import in ``module``."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.append((alias.name, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # `from formation import fast` imports the module formation.engine.fast
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.append((sub if sub in MODULES else target, node.lineno))
    return sorted({(_known(t), line) for t, line in found
                   if t == "formation" or t.startswith("formation.")}, key=lambda item: item[1])


def layer_of(module: str) -> str:
    rest = module.split(".", 1)[1] if "." in module else "__init__"
    for layer, members in LAYERS:
        if any(rest == member or rest.startswith(member + ".") for member in members):
            return layer
    raise AssertionError(f"{module} is in no layer: add it to LAYERS and to docs/architecture.md")


RANK = {layer: i for i, (layer, _) in enumerate(LAYERS)}


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _allowed(module: str, target: str) -> bool:
    return any(_within(module, m) for m in ALLOWED_MODULES) or any(
        _within(module, m) and _within(target, t) for m, t, _ in ALLOWED)


def _contract(target: str) -> bool:
    return any(target == c or target.startswith(c + ".") for c in CONTRACTS)


def _is_core(module: str) -> bool:
    return layer_of(module) not in ("plugins", "cli")


def _cli_command(module: str) -> str | None:
    """The command a module of the command line belongs to (``None``: a shared helper or main)."""
    name = module.split(".")[-1]
    if not module.startswith("formation.cli.") or name in CLI_SHARED or name == "main":
        return None
    return CLI_PARTS.get(name, name)


def violations() -> list[str]:
    found = []
    for module in MODULES:
        source = layer_of(module)
        for target, line in imports(module):
            if target == module or _allowed(module, target):
                continue
            goal = layer_of(target)
            why = f"{module} imports {target} (layer {source} -> layer {goal})"
            if _is_core(module) and goal in ("plugins", "cli"):
                found.append(f"{why}: the core imports no plug-in and no command line [line {line}]")
            elif source == "cli" and goal == "plugins":
                found.append(f"{why}: only the registry loads plug-ins [line {line}]")
            elif RANK[goal] > RANK[source]:
                found.append(f"{why}: a lower layer imports a higher one [line {line}]")
            elif source == "plugins" and goal != "plugins" and not _contract(target):
                found.append(f"{why}: a plug-in imports only the public contracts "
                             f"({', '.join(CONTRACTS)}) [line {line}]")
            elif source == "cli" and goal == "cli":
                mine, theirs = _cli_command(module), _cli_command(target)
                if theirs is not None and theirs != mine:
                    found.append(f"{why}: a command imports no other command; shared code lives in "
                                 f"cli/common.py [line {line}]")
    return found


# -- the tests ----------------------------------------------------------------------------

def test_every_module_is_in_a_layer():
    for module in MODULES:
        layer_of(module)


def test_the_layers_hold():
    found = violations()
    assert not found, f"{len(found)} layering violation(s):\n" + "\n".join(found)


def test_every_allowance_is_still_needed():
    """An allow-list entry that matches no import any more is removed."""
    stale = []
    for m, t, why in ALLOWED:
        if not any(_within(module, m) and any(_within(target, t) for target, _ in imports(module))
                   for module in MODULES):
            stale.append(f"{m} -> {t} ({why})")
    assert not stale, "allow-list entries that match nothing: " + "; ".join(stale)


def import_cycles() -> list[list[str]]:
    """Every strongly connected set of two or more modules in the import graph (Tarjan).

    Imports inside functions count: they hide a cycle from the interpreter, not from a reader.
    A module importing its own package (``from formation import __version__``) is an edge to
    the package's ``__init__``, whose names are imported lazily.
    """
    graph = {module: sorted({t for t, _ in imports(module) if t in MODULES and t != module})
             for module in MODULES}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in graph:
        if module not in index:
            visit(module)
    return cycles


def test_no_import_cycles():
    cycles = import_cycles()
    assert not cycles, "import cycles (each line one set of modules that import each other):\n" + \
        "\n".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_sees_a_cycle(monkeypatch):
    fake = {"formation.a": [("formation.b", 1)], "formation.b": [("formation.c", 1)],
            "formation.c": [("formation.a", 3)], "formation.d": [("formation.a", 1)]}
    monkeypatch.setitem(globals(), "MODULES", dict.fromkeys(fake))
    monkeypatch.setitem(globals(), "imports", lambda module: fake[module])
    assert import_cycles() == [["formation.a", "formation.b", "formation.c"]]


def test_the_checker_sees_a_violation():
    """The walk itself works: a plug-in import in the core and an upward import are found."""
    tree = ast.parse("from formation.plugins.obstacles import Circle\nfrom ..registry import x\n")
    assert [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)] == [
        "formation.plugins.obstacles", "registry"]
    assert layer_of("formation.plugins.obstacles") == "plugins"
    assert RANK[layer_of("formation.registry")] > RANK[layer_of("formation.params")]
    assert RANK[layer_of("formation.cli.simulate")] > RANK[layer_of("formation.api")]


def test_the_document_names_every_layer():
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    for layer, members in LAYERS:
        row = next((line for line in section.splitlines() if line.startswith(f"| {layer} |")), None)
        assert row is not None, f"docs/architecture.md, Layers: no row for layer {layer!r}"
        for member in members:
            if member != "__init__":
                assert f"`{member}`" in row, f"docs/architecture.md, Layers: {member} not in row {layer}"


def _plugin_class_names() -> set[str]:
    names = set()
    for module, path in MODULES.items():
        if layer_of(module) == "plugins":
            tree = ast.parse(path.read_text(encoding="utf-8"))
            names |= {n.name for n in tree.body if isinstance(n, ast.ClassDef) and not n.name.startswith("_")}
    return names


def test_the_compiled_path_names_no_plugin_class():
    names = _plugin_class_names()
    assert names, "no plug-in classes found"
    pattern = re.compile(r"\b(" + "|".join(sorted(map(re.escape, names))) + r")\b")
    hits = []
    for module, path in MODULES.items():
        if module == "formation.engine.fast" or module.startswith("formation.engine.fast."):
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
                for match in pattern.finditer(line):
                    hits.append(f"{module}:{number}: {match.group(0)}")
    assert not hits, "the compiled path names plug-in classes:\n" + "\n".join(hits)


def test_every_package_is_installed():
    """pyproject.toml lists its packages explicitly: a new package left out installs nothing
    (an editable install hides it; a wheel does not)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {"formation." + ".".join(p.parent.relative_to(ROOT / "formation").parts)
             if p.parent != ROOT / "formation" else "formation"
             for p in (ROOT / "formation").rglob("__init__.py") if "__pycache__" not in p.parts}
    assert found <= listed, f"pyproject.toml [tool.setuptools] packages misses {sorted(found - listed)}"


def test_the_old_compiled_path_still_imports_with_a_warning():
    """A kernel plug-in's tests written against 0.x (``formation.fast.supports``) keep working."""
    import importlib
    import sys
    import warnings

    import formation.engine.fast as moved

    sys.modules.pop("formation.fast", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = importlib.import_module("formation.fast")
    assert any(issubclass(w.category, DeprecationWarning) and "formation.engine.fast" in str(w.message)
               for w in caught)
    assert old.supports is moved.supports and old.unsupported is moved.unsupported


def test_every_exception_is_defined_in_errors_and_exported():
    """One hierarchy in one module (issue 27): a class deriving from an exception is defined in
    formation/errors.py (the modules that raise it import it from there), and formation
    exports it."""
    import inspect

    import formation
    import formation.errors as errors

    outside = []
    for module, path in MODULES.items():
        if not module.startswith("formation.") or module.startswith(("formation.plugins",
                                                                     "formation.cli")):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and module != "formation.errors" and \
                    not node.name.startswith("_") and any(
                    isinstance(b, ast.Name) and b.id.endswith(("Error", "Exception", "Exhausted",
                                                               "Interrupted", "Failure"))
                    for b in node.bases):
                outside.append(f"{module}.{node.name}")
    assert not outside, "exceptions defined outside formation/errors.py: " + ", ".join(outside)
    defined = [name for name, value in vars(errors).items()
               if inspect.isclass(value) and issubclass(value, BaseException)
               and value.__module__ == "formation.errors"]
    assert set(defined) <= set(formation.__all__), set(defined) - set(formation.__all__)


def test_the_core_never_imports_click():
    """The library speaks Python; only the command line (formation.cli) knows click (issue 27)."""
    found = []
    for module, path in MODULES.items():
        if not _is_core(module):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            found += [f"{module}:{node.lineno}" for n in names if n == "click" or n.startswith("click.")]
    assert not found, "the core imports click: " + ", ".join(found)
