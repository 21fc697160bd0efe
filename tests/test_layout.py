"""The package's layering (docs/internals.md): every import inside `unimate_jax`, at module top or
inside a function, points to its own layer or below, so the import graph cannot slip back."""
from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "unimate_jax"

# Top-level module or package -> layer, from the ground up (docs/internals.md, one section each).
LAYERS = {
    # 0: core (numpy only) and the small shared helpers
    "__init__": 0, "errors": 0, "fileio": 0, "rotations": 0, "names": 0, "skeleton": 0,
    "kinematics": 0, "animation": 0, "motion": 0, "contact": 0, "joint_groups": 0,
    "config_loading": 0, "caches": 0, "preview": 0,
    # 1: formats and text sources
    "io": 1, "text": 1,
    # 2: data, the model, the flow and the solvers
    "data": 2, "model": 2, "flow": 2, "sampling": 2, "solver": 2,
    # 3: pure metrics (numpy/scipy), then 4: post-processing built on them
    "metrics": 3,
    "post": 4,
    # 5: the model families: the interface and the paper family, the released family
    "family": 5, "official": 5,
    # 6: training beside inference, each over a family
    "train": 6, "inference": 6,
    # 7: what drives a model: the applications and the evaluation protocol
    "applications": 7, "eval": 7,
    # 8: the command line
    "cli": 8,
}
# Same layer, still forbidden: inference never imports training (a training workdir is opened by
# `train.export`, which imports inference, not the other way round).
FORBIDDEN = {("inference", "train")}


def _imports():
    """(importing module, its unit, imported module) for every `unimate_jax` import in the package."""
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        is_package = parts[-1] == "__init__"
        module = ".".join(parts[:-1] if is_package else parts)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: resolve against the importing module's package
                    base = module.split(".")[: len(module.split(".")) - node.level + is_package]
                    names = [".".join(base + ([node.module] if node.module else []))]
                else:
                    names = [node.module]
                if names == ["unimate_jax"]:  # `from unimate_jax import io, kinematics`
                    names = [f"unimate_jax.{a.name}" for a in node.names]
            else:
                continue
            for name in names:
                if name and name.split(".")[0] == "unimate_jax":
                    yield module, name


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_module_has_a_layer():
    units = {_unit(m) for m, _ in _imports()} | {p.stem if p.is_file() else p.name
                                                 for p in PACKAGE.iterdir()
                                                 if (p.suffix == ".py") or (p / "__init__.py").is_file()}
    assert units <= set(LAYERS), f"give these a layer in LAYERS and docs/internals.md: {sorted(units - set(LAYERS))}"


def test_imports_point_down():
    upward = []
    for module, name in _imports():
        src, dst = _unit(module), _unit(name)
        if dst == "__version__":  # `from unimate_jax import __version__`
            dst = "__init__"
        if dst not in LAYERS:
            continue  # a name handed on by unimate_jax/__init__ (checked by the next case)
        if LAYERS[dst] > LAYERS[src] or (src, dst) in FORBIDDEN:
            upward.append(f"{module} -> {name}")
    assert not upward, "imports pointing up a layer:\n" + "\n".join(upward)


def test_the_rules_the_layers_exist_for():
    """The three rules stated outright, so a change of LAYERS cannot quietly drop them."""
    pairs = {(_unit(m), _unit(n)) for m, n in _imports()}
    assert not {p for p in pairs if p[0] == "inference" and p[1] == "train"}
    assert not {p for p in pairs if p[0] == "metrics" and p[1] in ("post", "eval", "applications", "inference")}
    assert not {p for p in pairs if p[0] != "cli" and p[1] == "cli"}


def test_the_checker_sees_function_level_and_relative_imports(tmp_path, monkeypatch):
    """A wrong checker (top-level imports only, relative imports dropped) would pass anything."""
    pkg = tmp_path / "unimate_jax"
    (pkg / "metrics").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "metrics" / "__init__.py").write_text("from . import kinetic\n")
    (pkg / "metrics" / "kinetic.py").write_text("def f():\n    from ..post import foot_lock\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    got = set(_imports())
    assert ("unimate_jax.metrics.kinetic", "unimate_jax.post") in got
    assert ("unimate_jax.metrics", "unimate_jax.metrics") in got
