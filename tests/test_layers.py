"""The package's layers: components and config at the bottom, evaluation on top, no import circles.

Every import counts, including the lazy ones inside functions: a lazy import hides a circle from
Python, not from a reader.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "torchrl_robust"

# a layer may import its own layer and the ones listed after it, never one before it
LAYERS = [
    ("app",),  # what run.py does around Hydra
    ("evaluation",),
    ("trainers",),
    ("algorithms",),
    ("config", "objectives", "envs"),
    ("modules", "_specs", "_checks", "_lazy", "_files"),
]


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    graph = {}
    for path in PACKAGE.rglob("*.py"):
        name = _module_name(path)
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
        graph[name] = {m for m in found if m.startswith("torchrl_robust")}
    return graph


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) < 2:
        return None  # the top-level package re-exports the components
    return next((i for i, group in enumerate(LAYERS) if parts[1] in group), None)


def test_every_subpackage_has_a_layer():
    assert {_layer(m) for m in _imports() if m != "torchrl_robust"} - {None} == set(range(len(LAYERS)))
    unplaced = sorted(m for m in _imports() if m != "torchrl_robust" and _layer(m) is None)
    assert not unplaced, unplaced


def test_no_module_imports_a_layer_above_it():
    offenders = []
    for module, imported in _imports().items():
        own = _layer(module)
        for target in imported:
            other = _layer(target)
            if own is not None and other is not None and other < own:
                offenders.append(f"{module} -> {target}")
    assert not offenders, "\n".join(sorted(offenders))


def test_no_import_circles_between_modules():
    graph = _imports()
    known = set(graph)

    def resolve(target: str) -> str | None:
        # "from torchrl_robust.evaluation.summary import x" and "from torchrl_robust.evaluation import x"
        while target and target not in known:
            target = target.rpartition(".")[0]
        return target or None

    edges = {m: {t for t in map(resolve, imported) if t and t != m} for m, imported in graph.items()}
    # a package's __init__ re-exporting its own modules is not a circle
    for module, targets in edges.items():
        edges[module] = {
            t for t in targets if not module.startswith(t + ".") and not t.startswith(module + ".")
        }
    cycles = []
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join([*stack[stack.index(nxt) :], nxt]))
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for module in sorted(edges):
        if module not in state:
            visit(module, [module])
    assert not cycles, "\n".join(cycles)


@pytest.mark.parametrize("module", ["torchrl_robust.config"])
def test_config_imports_only_the_mixing_check(module):
    # and, inside the env probe only, the construction that drops MuJoCo's settotalmass notice
    assert _imports()[module] <= {"torchrl_robust._checks", "torchrl_robust.envs.quiet"}


def test_a_bad_command_line_is_answered_without_importing_torch():
    """run.py validates before it imports the trainer: an error or --help costs no torch import."""
    import subprocess
    import sys

    root = PACKAGE.parent
    probe = (
        "import runpy, sys; sys.argv = ['run.py', 'alpha=1.5']\n"
        "try:\n    runpy.run_path('run.py', run_name='__main__')\n"
        "except SystemExit as e:\n    print('exit', e.code, 'torch' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True, timeout=99)
    assert "alpha=1.5 is outside [0, 1]" in proc.stderr and proc.stdout.split()[-3:] == ["exit", "2", "False"]


def test_a_lazy_package_cannot_list_a_name_it_does_not_export():
    from torchrl_robust._lazy import lazy_exports

    namespace = {"__name__": "pkg", "__all__": ["Known", "Forgotten"]}
    with pytest.raises(ImportError, match=r"pkg.__all__ names \['Forgotten'\]"):
        lazy_exports(namespace, {"Known": "pkg.known"})
