"""The package's layers point one way: sim -> perception -> policies -> eval -> rl -> bench -> cli.

Every ``import mssearch...`` of every module, at the top or inside a function, goes to the module's own layer or
a lower one, and the modules' imports form no cycle; each module imports on its own in a fresh interpreter.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "mssearch"
# Lower number, lower layer. The shared modules (seed splits, schemas, atomic writes) sit below everything.
LAYERS = {
    "mssearch.seeds": 0,
    "mssearch.config": 0,
    "mssearch.io": 0,
    "mssearch.conf": 0,
    "mssearch.sim": 1,
    "mssearch.spec": 1,
    "mssearch.perception": 2,
    "mssearch.policies": 3,
    "mssearch.eval": 4,
    "mssearch.render": 4,
    "mssearch.rl": 5,
    "mssearch.bench": 6,
    "mssearch.cli": 7,
}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(module: str) -> int:
    for prefix in sorted(LAYERS, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return LAYERS[prefix]
    if module == "mssearch":
        return 0
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def imports(path: Path) -> list[tuple[str, bool]]:
    """(imported mssearch module, whether only for type checking) for every import statement in ``path``."""
    tree = ast.parse(path.read_text())
    typing_only = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            typing_only |= {id(child) for statement in node.body for child in ast.walk(statement)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mssearch"):
            for alias in node.names:  # "from mssearch.policies.learned import checkpoints" names a module
                candidate = f"{node.module}.{alias.name}"
                module = candidate if (PACKAGE.parent / Path(*candidate.split("."))).exists() else node.module
                found.append((module, id(node) in typing_only))
        elif isinstance(node, ast.Import):
            found += [
                (alias.name, id(node) in typing_only) for alias in node.names if alias.name.startswith("mssearch")
            ]
    return found


MODULES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def test_every_import_goes_to_the_same_or_a_lower_layer() -> None:
    upward = [
        f"{module} (layer {layer(module)}) imports {target} (layer {layer(target)})"
        for module, path in MODULES.items()
        for target, _ in imports(path)
        if layer(target) > layer(module)
    ]
    assert not upward, "\n".join(upward)


def test_the_imports_form_no_cycle() -> None:
    graph = {
        module: {target for target, typing in imports(path) if not typing and target in MODULES and target != module}
        for module, path in MODULES.items()
    }
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(module: str, trail: list[str]) -> bool:
        state[module] = 1
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                cycle.extend([*trail[trail.index(target) :], target] if target in trail else [module, target])
                return True
            if target not in state and visit(target, [*trail, target]):
                return True
        state[module] = 2
        return False

    for module in sorted(graph):
        if module not in state and visit(module, [module]):
            break
    assert not cycle, " -> ".join(cycle)


def test_the_checker_sees_a_lazy_upward_import(tmp_path: Path) -> None:
    """The checks above would pass vacuously if the parser missed imports inside functions."""
    source = tmp_path / "module.py"
    source.write_text("def f():\n    from mssearch.rl.push.sac import train_push\n    import mssearch.cli\n")
    assert [target for target, _ in imports(source)] == ["mssearch.rl.push.sac", "mssearch.cli"]
    assert layer("mssearch.rl.push.sac") > layer("mssearch.policies.setups")


def test_each_module_imports_alone_in_a_fresh_interpreter() -> None:
    """In layer order, each module imported with no other mssearch module loaded (third-party libraries stay
    loaded, so this is quick): a cycle that only a lucky import order hides fails here."""
    modules = sorted(MODULES, key=lambda module: (layer(module), module))
    script = (
        "import importlib, sys\n"
        "for name in sys.argv[1:]:\n"
        "    for loaded in [m for m in sys.modules if m == 'mssearch' or m.startswith('mssearch.')]:\n"
        "        del sys.modules[loaded]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as error:\n"
        "        sys.exit(f'{name}: {type(error).__name__}: {error}')\n"
    )
    result = subprocess.run([sys.executable, "-c", script, *modules], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]


HYDRA_HOOKS = {"mssearch.eval.sweep.on_multirun_end"}  # Hydra's Callback API hands over the composed root


def test_no_function_below_the_command_line_takes_the_root_config() -> None:
    """Outside ``mssearch.cli``, no function has a parameter of the root's type (``Config`` or a composed
    ``DictConfig``) and no module imports ``Config``: commands take the experiment spec, components their own
    sections (Hydra's callback hook aside, which reads only the command and the sweep dir)."""
    found = []
    for module, path in MODULES.items():
        if module == "mssearch.cli" or module.startswith("mssearch.cli."):
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "mssearch.config":
                found += [f"{module} imports Config" for alias in node.names if alias.name == "Config"]
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if f"{module}.{node.name}" in HYDRA_HOOKS:
                    continue
                for argument in [*node.args.args, *node.args.kwonlyargs]:
                    annotation = ast.unparse(argument.annotation) if argument.annotation is not None else ""
                    if {"Config", "DictConfig"} & set(annotation.replace("|", " ").split()):
                        found.append(f"{module}.{node.name}({argument.arg}: {annotation})")
    assert not found, "\n".join(found)


def test_the_root_check_sees_a_function_that_takes_the_root(tmp_path: Path) -> None:
    """The check above would pass vacuously if it missed an annotation."""
    tree = ast.parse("def f(cfg: Config | None, x: int) -> None: ...\n")
    (function,) = [node for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)]
    annotation = ast.unparse(function.args.args[0].annotation)
    assert {"Config", "DictConfig"} & set(annotation.replace("|", " ").split())


def test_no_component_takes_an_untyped_config() -> None:
    """Outside the CLI, a function that takes a config says which schema (a section, or the root ``Config`` for
    the factories and commands that unpack it), never ``Any``."""
    untyped = []
    for module, path in MODULES.items():
        if module == "mssearch.cli" or module.startswith("mssearch.cli."):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for argument in [*node.args.args, *node.args.kwonlyargs]:
                    annotation = ast.unparse(argument.annotation) if argument.annotation is not None else "Any"
                    if argument.arg in ("cfg", "config") and annotation in ("Any", "object"):
                        untyped.append(f"{module}.{node.name}({argument.arg}: {annotation})")
    assert not untyped, "\n".join(untyped)


def test_every_package_ships_in_the_wheel() -> None:
    """``pip install .`` installs the packages pyproject.toml lists: a new subpackage missing there would import
    here (from the source tree) and fail for a user."""
    import tomllib

    listed = set(tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    packages = {module_name(path.parent / "__init__.py") for path in PACKAGE.rglob("*.py")}
    assert packages <= listed, sorted(packages - listed)
    assert all(
        (PACKAGE.parent / Path(*name.split("."))).is_dir() or name.startswith("mssearch.conf") for name in listed
    )
