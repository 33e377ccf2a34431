"""The layout as a contract: the layers of pyproject.toml (lint-imports), no import cycles, no
private names imported across modules, small modules and thin CLI commands."""
import ast
import subprocess
from pathlib import Path

import nanopos_cli
from clirun import console_script

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = Path(nanopos_cli.__file__).resolve().parent      # the installed package
MAX_MODULE_LINES = 400
MAX_COMMAND_LINES = 40


def _modules() -> dict[str, Path]:
    out = {}
    for f in PACKAGE.rglob("*.py"):
        parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _imports(name: str, path: Path):
    """(imported module, imported names) for every import in the module, lazy ones included."""
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([mod] if mod else []))
            yield mod, [a.name for a in node.names]


def test_layers_contract_holds(tmp_path):
    r = subprocess.run([console_script("lint-imports"), str(ROOT / "pyproject.toml")],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "0 broken" in r.stdout and "3 kept" in r.stdout


def test_no_import_cycles():
    mods = _modules()
    graph = {m: set() for m in mods}
    for m, f in mods.items():
        for target, names in _imports(m, f):
            for cand in [f"{target}.{n}" for n in names] + [target]:
                if cand in mods and cand != m and not m.startswith(cand + "."):
                    graph[m].add(cand)
                    break
    # Tarjan's strongly connected components: a component of two or more is a cycle
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert len(graph) > 60
    assert not cycles, cycles


def test_no_private_names_imported_across_modules():
    bad = []
    for m, f in _modules().items():
        for target, names in _imports(m, f):
            if target.startswith("nanopos_cli") and target != m:
                bad += [f"{m} imports {target}.{n}" for n in names
                        if n.startswith("_") and not n.startswith("__")]
    assert not bad, bad


def test_modules_are_small_and_commands_thin():
    long_modules = {m: n for m, f in _modules().items()
                    if (n := len(f.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not long_modules, long_modules
    fat = []
    for f in (PACKAGE / "cli").glob("*.py"):
        for node in ast.parse(f.read_text()).body:
            if isinstance(node, ast.FunctionDef) and any(
                    isinstance(d, ast.Call) and getattr(d.func, "attr", "") == "command"
                    for d in node.decorator_list):
                body = node.end_lineno - node.body[0].lineno + 1
                if body > MAX_COMMAND_LINES:
                    fat.append(f"{f.name}:{node.name} ({body} lines)")
    assert not fat, fat
