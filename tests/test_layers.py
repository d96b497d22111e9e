"""The package's layers: imports only go down, no two modules import each other, files and
functions stay small (README "Python API" and ``dem/__init__.py`` name the layers)."""
from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: layer of each package prefix (the longest matching prefix wins); a module may import its
#: own layer and the layers below it
LAYERS = [
    ("dem.util", 0), ("dem.engine", 1), ("dem.io", 2), ("dem.render", 3), ("dem.trials", 4),
    ("dem.cli", 5), ("calib.errors", 6), ("calib.vision", 7), ("calib.fit", 8),
    ("calib.gap", 9), ("calib.report", 9), ("calib.cli", 10),
]
#: the vision pipeline measures footage: of the DEM package it may use the utilities only
VISION_MAY_IMPORT_FROM_DEM = ("dem.util",)
MAX_FILE_LINES = 500
MAX_FUNCTION_LINES = 100
#: functions allowed past MAX_FUNCTION_LINES, with the reason
LONG_FUNCTIONS = {
    ("dem/engine/pair_kernel.py", "pair_forces"): "the compiled pair pass; each of its three passes is a loop over one chunk",
    ("dem/engine/gather_kernel.py", "gather_forces"): "the compiled gather; one loop over the work blocks",
}


def _modules():
    for pkg in ("dem", "calib"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            yield ".".join(parts), path


def _layer(module: str):
    best = None
    for prefix, rank in LAYERS:
        if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > len(best[0])):
            best = (prefix, rank)
    return None if best is None else best[1]


def _imports(path: pathlib.Path, module: str, is_package: bool):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base if is_package else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield target
            for a in node.names:      # `from dem.engine import geometry` imports a module
                yield f"{target}.{a.name}"


def _graph():
    mods = dict(_modules())
    graph = {}
    for mod, path in mods.items():
        deps = set()
        for target in _imports(path, mod, path.name == "__init__.py"):
            if target in mods and target != mod:
                deps.add(target)
        graph[mod] = deps
    return graph


def test_imports_only_go_down():
    bad = []
    for mod, deps in _graph().items():
        mine = _layer(mod)
        if mine is None:            # the facades dem/__init__, calib/__init__
            continue
        for d in deps:
            theirs = _layer(d)
            if theirs is not None and theirs > mine:
                bad.append(f"{mod} -> {d}")
            if mod.startswith("calib.vision") and d.startswith("dem") and \
                    not d.startswith(VISION_MAY_IMPORT_FROM_DEM):
                bad.append(f"{mod} -> {d} (vision must not import the engine)")
    assert not bad, "imports that go up a layer: " + "; ".join(sorted(bad))


def test_no_import_cycles():
    graph = _graph()
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 1
        for d in graph.get(m, ()):
            if d in ("dem", "calib"):
                continue
            if state.get(d) == 1:
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]) if d in stack else f"{m} -> {d}")
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(cycles)


def test_files_and_functions_are_small():
    long_files, long_funcs = [], []
    for mod, path in _modules():
        text = path.read_text()
        rel = str(path.relative_to(ROOT))
        if text.count("\n") > MAX_FILE_LINES:
            long_files.append(f"{rel} ({text.count(chr(10))} lines)")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES and (rel, node.name) not in LONG_FUNCTIONS:
                    long_funcs.append(f"{rel}:{node.name} ({n} lines)")
    assert not long_files, f"files over {MAX_FILE_LINES} lines: " + ", ".join(long_files)
    assert not long_funcs, f"functions over {MAX_FUNCTION_LINES} lines: " + ", ".join(long_funcs)


def test_the_layer_check_sees_an_upward_import(tmp_path):
    """The checker itself: a module of the engine importing a trial is caught."""
    assert _layer("dem.engine.simulation") < _layer("dem.trials.hopper")
    assert _layer("calib.vision.measure") > _layer("dem.trials.hopper")
    assert "dem.trials.hopper" in set(_imports(
        _write(tmp_path, "from dem.trials.hopper import run_hopper_trial\n"), "dem.engine.x", False))


def _write(tmp_path, text):
    p = tmp_path / "m.py"
    p.write_text(text)
    return p
