"""The architecture rules of docs/design.md, checked on the source with ``ast``.

* No import cycle between modules (function-level imports included).
* The layers point one way: ``datagen`` -> {``workflows``, ``monorec``} -> ``base``: ``base``
  imports no project package, ``monorec`` neither ``datagen`` nor ``workflows``, ``workflows``
  neither ``datagen`` nor ``monorec``.
* No module of the packages over 450 lines, no function over 80; ``os.replace`` in one module only.
* Another package is imported only through its top level, by the names its ``__all__``
  lists; each top-level ``__all__`` is exactly what code outside the package imports from it.
* No public class name defined in two modules, and no module-level alias named like a class.
* Every file name under OUT (the ``build-masks`` output folder) is spelled in one module, ``datagen.out.names``.
* Files cited in code and docs exist in the repository.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import re
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("base", "monorec", "datagen", "workflows")
MAX_LINES = 450
MAX_FUNCTION_LINES = 80  # from the def line to the last, docstring included


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}


def _imports(name: str, tree: ast.AST) -> set[str]:
    """Project modules that ``name`` imports anywhere (module level or inside functions)."""
    is_pkg = MODULES[name].name == "__init__.py"
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [module] + [f"{module}.{a.name}" for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


GRAPH = {name: _imports(name, tree) for name, tree in TREES.items()}


def _package(module: str) -> str:
    return module.split(".")[0]


def test_monorec_imports_neither_datagen_nor_workflows():
    bad = sorted(
        (m, i)
        for m, deps in GRAPH.items()
        if _package(m) == "monorec"
        for i in deps
        if _package(i) in ("datagen", "workflows")
    )
    assert not bad


def test_workflows_imports_neither_datagen_nor_monorec():
    bad = sorted(
        (m, i)
        for m, deps in GRAPH.items()
        if _package(m) == "workflows"
        for i in deps
        if _package(i) in ("datagen", "monorec")
    )
    assert not bad


def test_base_imports_no_project_package():
    bad = sorted((m, i) for m, deps in GRAPH.items() if _package(m) == "base" for i in deps if _package(i) != "base")
    assert not bad


def _top_level_imports(folders) -> list[tuple[str, str, str, str]]:
    """``(file, importing package, imported module, name)`` of every ``from X import name`` of a project package."""
    found = []
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            own = path.relative_to(ROOT).parts[0]
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    if _package(node.module) in PACKAGES and _package(node.module) != own:
                        found += [(str(path.relative_to(ROOT)), own, node.module, a.name) for a in node.names]
                elif isinstance(node, ast.Import):
                    found += [
                        (str(path.relative_to(ROOT)), own, a.name, "")
                        for a in node.names
                        if _package(a.name) in PACKAGES and _package(a.name) != own
                    ]
    return found


PRODUCT_IMPORTS = _top_level_imports(PACKAGES)
OUTSIDE_IMPORTS = _top_level_imports(("tests", "benchmarks", "docs"))


def test_other_packages_are_imported_through_their_top_level_and_all():
    public = {pkg: set(importlib.import_module(pkg).__all__) for pkg in PACKAGES}
    bad = [
        (file, module, name)
        for file, _, module, name in PRODUCT_IMPORTS
        if module != _package(module) or name not in public[module]
    ]
    assert not bad


@pytest.mark.parametrize("pkg", PACKAGES)
def test_each_top_level_all_is_what_other_code_imports(pkg):
    # Tests and benchmarks may reach into submodules; what they import from the top level counts too.
    module = importlib.import_module(pkg)
    submodules = {p.stem for p in (ROOT / pkg).glob("*.py")} | {p.name for p in (ROOT / pkg).iterdir() if p.is_dir()}
    used = {name for _, _, mod, name in PRODUCT_IMPORTS if mod == pkg}
    used |= {name for _, _, mod, name in OUTSIDE_IMPORTS if mod == pkg and name not in submodules}
    assert set(getattr(module, "__all__", [])) == used
    for name in used:
        getattr(module, name)  # each name resolves


def test_no_import_cycle():
    # A package's __init__ that re-exports its submodules is not a cycle of ideas:
    # only edges between non-package modules, and from modules to packages' own code, count.
    graph = {
        m: {d for d in deps if MODULES[d].name != "__init__.py"}
        for m, deps in GRAPH.items()
        if MODULES[m].name != "__init__.py"
    }
    cycles = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep) :] + [dep])
            elif dep not in state:
                visit(dep)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_no_module_over_the_line_limit():
    long = {name: n for name, path in MODULES.items() if (n := len(path.read_text().splitlines())) > MAX_LINES}
    assert not long


def test_no_function_over_the_line_limit():
    long = sorted(
        (name, node.name, node.end_lineno - node.lineno + 1)
        for name, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    )
    assert not long


def test_os_replace_in_one_module():
    users = sorted(
        name
        for name, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and node.attr == "replace"
        and isinstance(node.value, ast.Name)
        and node.value.id == "os"
    )
    assert set(users) == {"base.files"}


def test_no_public_class_defined_twice():
    where = defaultdict(list)
    for name, tree in TREES.items():
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                where[node.name].append(name)
    assert not {cls: mods for cls, mods in where.items() if len(mods) > 1}


def test_no_alias_shares_a_class_name():
    classes = {node.name for tree in TREES.values() for node in tree.body if isinstance(node, ast.ClassDef)}
    bad = sorted(
        (name, target.id)
        for name, tree in TREES.items()
        for node in tree.body
        if isinstance(node, (ast.Assign, ast.AnnAssign))
        for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
        if isinstance(target, ast.Name) and target.id in classes
    )
    assert not bad


OUT_NAMES_MODULE = "datagen.out.names"
# Names only OUT has: no string of any product package spells them outside OUT_NAMES_MODULE.
OUT_ONLY_NAMES = (
    "summary.json",
    "record.json",
    "report.html",
    "pointcloud.json",
    "evaluation.json",
    "run-config.yaml",
    "index_mask.json",
)
# Names OUT shares with other layers: the engine's default report name (workflows), the official sample key and
# shard dataset (monorec); datagen spells them only in OUT_NAMES_MODULE.
OUT_SHARED_NAMES = ("run-report.json", "mvobj_mask", "mvobj_ignore")


def _strings(tree: ast.AST) -> list[tuple[int, str]]:
    """``(line, text)`` of every string constant but docstrings (and other bare string statements)."""
    bare = {id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Expr)}
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in bare
    ]


def test_out_file_names_are_spelled_in_one_module():
    names = importlib.import_module(OUT_NAMES_MODULE)
    spelled = {v for k, v in vars(names).items() if k.isupper() and isinstance(v, str)}
    assert set(OUT_ONLY_NAMES + OUT_SHARED_NAMES) <= spelled
    bad = []
    for module, tree in TREES.items():
        if module == OUT_NAMES_MODULE:
            continue
        checked = OUT_ONLY_NAMES + (OUT_SHARED_NAMES if _package(module) == "datagen" else ())
        bad += [(module, line, text) for line, text in _strings(tree) for name in checked if name in text]
    assert not bad


@pytest.mark.parametrize("function", ["run_guarded", "describe_os_error", "mask_figures", "pixel_counts"])
def test_shared_ideas_are_defined_once(function):
    where = [
        name
        for name, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name == function
    ]
    assert len(where) == 1, where


def _is_outside_exception(base: ast.expr) -> bool:
    """Whether a base class written as ``Name`` (a builtin) or ``module.Name`` (e.g. pickle's) is an exception."""
    if isinstance(base, ast.Name):
        value = getattr(builtins, base.id, None)
    elif isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name):
        try:
            value = getattr(importlib.import_module(base.value.id), base.attr, None)
        except ImportError:
            value = None
    else:
        value = None
    return isinstance(value, type) and issubclass(value, BaseException)


def _exception_names() -> set[str]:
    """Classes of the packages that derive (directly or through each other) from an exception."""
    classes = [node for tree in TREES.values() for node in ast.walk(tree) if isinstance(node, ast.ClassDef)]
    known = {node.name for node in classes if any(_is_outside_exception(b) for b in node.bases)}
    changed = True
    while changed:
        changed = False
        for node in classes:
            names = {b.id if isinstance(b, ast.Name) else getattr(b, "attr", "") for b in node.bases}
            if node.name not in known and names & known:
                known.add(node.name)
                changed = True
    return known


def test_every_class_named_error_is_an_exception():
    exceptions = _exception_names()
    bad = sorted(
        f"{name}.{node.name}"
        for name, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, ast.ClassDef) and node.name.endswith("Error") and node.name not in exceptions
    )
    assert not bad


def test_only_packages_declare_all():
    # A plain module's names are imported from where they are defined; re-exports belong to packages.
    bad = sorted(
        name
        for name, tree in TREES.items()
        if MODULES[name].name != "__init__.py"
        for node in tree.body
        if isinstance(node, (ast.Assign, ast.AnnAssign))
        and any(
            isinstance(t, ast.Name) and t.id == "__all__"
            for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
        )
    )
    assert not bad


def test_no_product_module_is_named_like_a_test():
    bad = [str(path) for path in MODULES.values() if re.fullmatch(r"test_.*\.py|.*_test\.py", path.name)]
    assert not bad


def _design_layout() -> set[str]:
    """Module paths in docs/design.md's layout block: a ``pkg/`` line opens a package, indented lines name files."""
    text = (ROOT / "docs" / "design.md").read_text()
    block = text.split("## Layout and dependencies", 1)[1].split("```", 2)[1]
    listed, package = set(), None
    for line in block.splitlines():
        if not line.strip():
            continue
        if not line.startswith(" "):
            head = line.split()[0]
            package = head.rstrip("/") if head.rstrip("/") in PACKAGES else None
        elif package is not None:
            listed.add(f"{package}/{line.split()[0]}")
    return listed


def test_design_lists_every_module_of_the_packages():
    modules = {str(p.relative_to(ROOT)) for p in MODULES.values() if p.name != "__init__.py"}
    listed = _design_layout()
    assert not modules - listed, "modules missing from docs/design.md's layout"
    assert not listed - modules, "docs/design.md lists modules that do not exist"


CITED = re.compile(
    r"(?<![\w./-])((?:docs|configs|benchmarks|tests|base|monorec|datagen|workflows)/[\w./-]+\.(?:md|py|yaml))"
)
UPPER_DOCS = re.compile(r"\b(DESIGN\.md|DEVELOPERS\.md)\b")


@pytest.mark.parametrize("folder", [*PACKAGES, "docs", "benchmarks", "configs", "tests"])
def test_cited_files_exist(folder):
    missing = []
    for path in sorted((ROOT / folder).rglob("*")):
        if path.suffix not in (".py", ".md", ".yaml") or not path.is_file():
            continue
        text = path.read_text()
        missing += [f"{path.relative_to(ROOT)}: {m}" for m in UPPER_DOCS.findall(text)]
        missing += [
            f"{path.relative_to(ROOT)}: {m}" for m in CITED.findall(text) if not (ROOT / m.rstrip(".")).exists()
        ]
    assert not missing


# ---------------------------------------------------------------- benchmarks/ (issue 20, item 7)

BENCHMARKS = ROOT / "benchmarks"
OFFICIAL_BASELINE = "official_baseline"  # the official algorithm re-implemented: the reference, not product code
PATH_EDITORS = {"addsitedir"}  # site.addsitedir puts a folder on sys.path too


def _is_sys_path(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Attribute)
        and node.attr == "path"
        and isinstance(node.value, ast.Name)
        and node.value.id == "sys"
    )


def _sys_path_edits(source: str) -> list[int]:
    """Lines that change ``sys.path``: assignments to it or its items, its methods called, ``from sys import path``."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        targets = []
        if isinstance(node, (ast.Assign, ast.Delete)):
            targets = node.targets
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        if any(_is_sys_path(t) or (isinstance(t, ast.Subscript) and _is_sys_path(t.value)) for t in targets):
            lines.append(node.lineno)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if _is_sys_path(node.func.value) or node.func.attr in PATH_EDITORS:
                lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and node.module == "sys" and any(a.name == "path" for a in node.names):
            lines.append(node.lineno)
    return lines


@pytest.mark.parametrize(
    "source",
    [
        "import sys\nsys.path.insert(0, 'x')",
        "import sys\nsys.path.append('x')",
        "import sys\nsys.path.extend(['x'])",
        "import sys\nsys.path = ['x']",
        "import sys\nsys.path[:0] = ['x']",
        "import sys\nsys.path += ['x']",
        "import site\nsite.addsitedir('x')",
        "from sys import path\npath.insert(0, 'x')",
    ],
)
def test_the_sys_path_check_finds_an_edit(source):
    assert _sys_path_edits(source)


def test_the_sys_path_check_passes_reading_it():
    assert not _sys_path_edits("import sys\nprint(sys.path[0], 'x' in sys.path, list(sys.path))")


def test_no_benchmark_edits_sys_path():
    # Scripts run as `python benchmarks/<script>.py`: benchmarks/ is then first on sys.path, so shared helpers
    # (benchmarks/common.py) import by name.
    edits = {
        str(path.relative_to(ROOT)): lines
        for path in sorted(BENCHMARKS.rglob("*.py"))
        if (lines := _sys_path_edits(path.read_text()))
    }
    assert not edits


def _imported_names(tree: ast.AST) -> set[str]:
    """Modules imported (``import``, ``from ... import``, ``importlib.import_module("...")``) and names from them."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            names |= {node.module or ""} | {a.name for a in node.names}
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module":
            names |= {a.value for a in node.args if isinstance(a, ast.Constant) and isinstance(a.value, str)}
    return names


def test_no_benchmark_keeps_a_copy_of_older_product_code():
    # Older implementations are timed from a git worktree of their commit (benchmarks/common.py,
    # --baseline-commit / --baseline-code), not from a copy kept under benchmarks/.
    assert not (BENCHMARKS / "depth_classical_baseline.py").exists()
    copies = sorted(p.name for p in BENCHMARKS.rglob("*_baseline.py") if p.stem != OFFICIAL_BASELINE)
    assert not copies
    imported = {
        str(path.relative_to(ROOT)): sorted(
            n
            for n in _imported_names(ast.parse(path.read_text()))
            if n.rpartition(".")[2].endswith("_baseline") and n.rpartition(".")[2] != OFFICIAL_BASELINE
        )
        for path in sorted(BENCHMARKS.rglob("*.py"))
    }
    assert not {file: names for file, names in imported.items() if names}
