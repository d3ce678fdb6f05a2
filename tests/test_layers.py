"""The layering of DESIGN.md §1, read from the source's imports (lazy ones included):
sim < scenarios < control < env < agents < evaluate < sumo < train < report < commands
(sumo, the optional SUMO backend, builds on evaluate's records; commands and the report import
it only when SUMO is asked for).

A module may import its own folder and the folders below it, never a folder above it, so no
import cycle can span two folders.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "hybridhrl"
LAYERS = ("sim", "scenarios", "control", "env", "agents", "evaluate", "sumo", "train", "report",
          "commands")
BASE = ("_checks", "_io")  # helpers every layer may use; they import nothing of the package
TOP = {"cli": "commands"}  # top-level modules that belong to a layer


def layer_of(module: str) -> int | None:
    """Rank of a `hybridhrl.<...>` module in LAYERS (-1 for the base helpers), None for the
    package itself."""
    parts = module.split(".")
    if parts[0] != "hybridhrl" or len(parts) == 1:
        return None
    head = TOP.get(parts[1], parts[1])
    if head in BASE:
        return -1
    return LAYERS.index(head) if head in LAYERS else None  # e.g. `__version__`


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every `hybridhrl` module the file imports, at any depth."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("hybridhrl")]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.startswith("hybridhrl"):
            if node.module == "hybridhrl":  # `from hybridhrl import env`
                found += [(node.lineno, f"hybridhrl.{a.name}") for a in node.names]
            else:
                found.append((node.lineno, node.module))
    return found


def modules():
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent).with_suffix("")
        name = ".".join(rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        yield name, path


def test_every_folder_is_a_known_layer():
    folders = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert folders <= set(LAYERS), folders - set(LAYERS)


@pytest.mark.parametrize("name,path", list(modules()), ids=lambda v: str(v))
def test_imports_go_downward_only(name, path):
    own = layer_of(name)
    if own is None:  # the package facade re-exports lazily
        return
    bad = [(line, mod) for line, mod in imports_of(path)
           if (layer_of(mod) is not None and layer_of(mod) > own)]
    assert not bad, (f"{name} ({LAYERS[own] if own >= 0 else 'base'}) imports from above: "
                     + ", ".join(f"line {line}: {mod}" for line, mod in bad))


def test_the_base_helpers_import_nothing_of_the_package():
    for helper in BASE:
        assert not imports_of(SRC / f"{helper}.py")


def test_the_checker_sees_lazy_and_from_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import os\nfrom hybridhrl import env\n\ndef g():\n"
                 "    from hybridhrl.train.loop import make_train\n    import hybridhrl.sim.idm\n")
    assert imports_of(f) == [(2, "hybridhrl.env"), (5, "hybridhrl.train.loop"),
                             (6, "hybridhrl.sim.idm")]
    assert layer_of("hybridhrl.train.loop") > layer_of("hybridhrl.env.env") > layer_of(
        "hybridhrl.control.pid") > layer_of("hybridhrl._io")
    assert layer_of("hybridhrl.cli") == LAYERS.index("commands")
