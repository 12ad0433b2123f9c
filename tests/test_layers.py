"""The layer rule as a test: imports flow one way.

Every module of src/pcmpc is parsed (not imported) and its imports resolved to pcmpc
modules. The core (config, cloud, model, problem, kernel_data, solver, controller and
their helpers) must not import sim, plots, ros, replay, cli or matplotlib; sim must not
import plots or matplotlib; nothing but the ROS nodes imports ROS middleware.
"""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "pcmpc"
#: top-level parts of pcmpc that are not the core
OUTER = ("sim", "plots", "ros", "replay", "cli")
MIDDLEWARE = ("rclpy", "rospy", "rosgraph", "roslaunch", "rosbags")


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Absolute names of everything the module imports (relative imports resolved)."""
    return _imports_of(path.read_text(), _module_name(path), path.name == "__init__.py")


def _imports_of(text: str, name: str, is_package: bool) -> set[str]:
    tree = ast.parse(text)
    package = name if is_package else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


MODULES = sorted(p for p in SRC.rglob("*.py"))


def _part(name: str) -> str:
    """'pcmpc.sim.runner' -> 'sim'; 'pcmpc.solver.outer' -> 'solver'."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


def _is_core(path: Path) -> bool:
    return _part(_module_name(path)) not in OUTER and _module_name(path) != "pcmpc"


def test_the_parser_sees_every_module():
    assert len(MODULES) > 30
    names = {_module_name(p) for p in MODULES}
    assert {"pcmpc.controller", "pcmpc.problem", "pcmpc.solver.outer"} <= names


@pytest.mark.parametrize("path", [p for p in MODULES if _is_core(p)], ids=lambda p: _module_name(p))
def test_core_imports_no_outer_layer(path):
    bad = sorted(
        m for m in _imports(path)
        if (m.startswith("pcmpc.") and _part(m) in OUTER) or m.split(".")[0] in ("matplotlib", *MIDDLEWARE)
    )
    assert not bad, f"{_module_name(path)} (core) imports {bad}"


@pytest.mark.parametrize("path", [p for p in MODULES if _part(_module_name(p)) == "sim"], ids=lambda p: _module_name(p))
def test_sim_imports_no_plots_ros_or_cli(path):
    bad = sorted(
        m for m in _imports(path)
        if (m.startswith("pcmpc.") and _part(m) in ("plots", "ros", "replay", "cli"))
        or m.split(".")[0] in ("matplotlib", *MIDDLEWARE)
    )
    assert not bad, f"{_module_name(path)} (sim) imports {bad}"


def test_only_ros_nodes_and_replay_readers_import_middleware():
    allowed = ("pcmpc.ros", "pcmpc.replay")
    for path in MODULES:
        name = _module_name(path)
        if name.startswith(allowed):
            continue
        bad = sorted(m for m in _imports(path) if m.split(".")[0] in MIDDLEWARE)
        assert not bad, f"{name} imports ROS middleware {bad}"


def test_the_rule_catches_a_violation():
    # The checker itself: relative and absolute imports upwards are resolved and caught
    # (guards against a parser that silently sees nothing).
    text = "from ..sim import runner\nfrom .. import plots\nimport matplotlib.pyplot as plt\nfrom . import common\n"
    got = _imports_of(text, "pcmpc.solver.fake", False)
    assert {"pcmpc.sim", "pcmpc.sim.runner", "pcmpc.plots", "matplotlib.pyplot", "pcmpc.solver.common"} <= got
    assert _imports_of("from .outer import X\n", "pcmpc.solver", True) >= {"pcmpc.solver.outer"}
