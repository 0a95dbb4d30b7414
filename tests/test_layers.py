"""The package's layers (docs/index.md): every import points down, and the lower layers
import without torch."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rfdan"
# Lowest first; a module may import its own layer and those before it, never one after.
LAYERS = [("errors", "atomic", "shipped", "log", "stop", "limits"), ("grid",), ("world",), ("control",), ("envs",), ("dan",), ("zoo",),
          ("feedback",), ("fieldstate",), ("registry",), ("experiments",), ("cli", "__main__")]
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}


def module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def rfdan_imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, imported module, at module level) for every ``rfdan`` import of a file; those
    under ``if TYPE_CHECKING:`` are for annotations only and never run."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    typing_only = {id(m) for n in ast.walk(tree) if isinstance(n, ast.If)
                   and ast.unparse(n.test) == "TYPE_CHECKING" for m in ast.walk(n)}
    found = []
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            if name.split(".")[0] == "rfdan" and name != "rfdan":
                found.append((node.lineno, name, id(node) in top))
    return found


def layer_of(module: str) -> str | None:
    """``rfdan.world.sim`` -> ``world``; None for the package face (``rfdan`` itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def all_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def test_every_module_is_in_a_layer():
    strays = [m for m in all_modules() if layer_of(m) is not None and layer_of(m) not in RANK]
    assert not strays, f"modules outside every layer (add them to LAYERS): {strays}"


def test_no_module_imports_a_layer_above_its_own():
    modules = all_modules()
    upward = []
    for module, path in modules.items():
        own = layer_of(module)
        if own is None:
            continue
        for line, name, _ in rfdan_imports(path):
            target = layer_of(name)
            if target in RANK and RANK[target] > RANK[own]:
                upward.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {name}")
    assert not upward, "imports that point up:\n" + "\n".join(upward)


def import_graph(package: Path) -> dict[str, set[str]]:
    """Module -> the rfdan modules it imports, at module level or inside a function."""
    modules = {module_name(p, package): p for p in sorted(package.rglob("*.py"))}
    graph = {m: {n for _, n, _ in rfdan_imports(p) if n in modules and n != m}
             for m, p in modules.items()}
    for m in graph:  # importing rfdan.a.b imports the package rfdan.a first (unless m is in it)
        parents = {".".join(n.split(".")[:k]) for n in set(graph[m])
                   for k in range(2, n.count(".") + 1)}
        graph[m] |= {p for p in parents if p != m and not m.startswith(p + ".")}
    return graph


def find_circle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return path + [m, n]
            if n not in state and (circle := visit(n, path + [m])):
                return circle
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (circle := visit(m, [])):
            return circle
    return None


def test_the_import_graph_has_no_circle():
    circle = find_circle(import_graph(PACKAGE))
    assert circle is None, "import circle: " + " -> ".join(circle)


def test_the_circle_finder_finds_one():
    assert find_circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_circle({"a": {"b"}, "b": set()}) is None


def test_the_scan_sees_an_upward_import(tmp_path):
    # The scan itself could pass by seeing nothing: it must see this one.
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from rfdan.dan.agent import load_agent\n")
    assert [(n, top) for _, n, top in rfdan_imports(bad)] == [
        ("rfdan.dan.agent", False), ("rfdan.dan.agent.load_agent", False)]


def test_the_grid_knows_nothing_of_the_paper():
    """rfdan/grid/ imports only the plumbing, even for annotations (no TYPE_CHECKING
    circle either): the experiments build on it, never it on them."""
    plumbing = set(LAYERS[0])
    found = []
    for path in sorted((PACKAGE / "grid").glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):  # every import, TYPE_CHECKING blocks included
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                parts = name.split(".")
                if parts[0] == "rfdan" and len(parts) > 1 and parts[1] not in plumbing | {"grid"}:
                    found.append(f"{path.name}:{node.lineno} imports {name}")
    assert not found, found


# Adapters to torch libraries, torch by design: SB3 is built on it.
TORCH_BY_DESIGN = ("rfdan.envs.sb3_vector",)


@pytest.mark.parametrize("packages", [
    "rfdan.grid rfdan.world rfdan.control rfdan.envs rfdan.feedback.deploy "
    "rfdan.feedback.estimate rfdan.registry rfdan.shipped",
    "rfdan"])
def test_the_lower_layers_and_the_package_face_import_without_torch(packages):
    code = ("import importlib, pkgutil, sys\n"
            f"for name in {packages.split()!r}:\n"
            "    pkg = importlib.import_module(name)\n"
            "    for m in pkgutil.iter_modules(getattr(pkg, '__path__', [])):\n"
            f"        if name != 'rfdan' and f'{{name}}.{{m.name}}' not in {TORCH_BY_DESIGN!r}:\n"
            "            importlib.import_module(f'{name}.{m.name}')\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'torch')[:3])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]", f"torch was imported: {out.stdout}"


def test_the_package_face_gives_its_names_from_their_modules():
    import rfdan
    from rfdan.control.evaluate import evaluate
    assert rfdan.evaluate is evaluate
    assert set(rfdan.__all__) <= set(dir(rfdan))
    for name in rfdan.__all__:
        assert getattr(rfdan, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        rfdan.nothing  # noqa: B018
