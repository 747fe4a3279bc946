"""The import rule of DESIGN.md, as code: which part of acbins may import which.

    cli -> pipeline | evaluate | pick -> model, data, viz, curate -> store
        -> sources, render, sim, grasps, synth -> core (conventions, se3, bins, errors, ...)

A module may import its own part and the parts of lower layers, never a higher one; pipeline
and evaluate do not import each other, and the pipeline imports nothing of the model layer.
Where a layer has an order (:data:`ORDER`: the core, the sources layer and the model layer),
a part imports only the parts before it in that order (``grasps`` may import ``sim`` and
``sources``, ``synth`` may import ``grasps``; ``model`` may import ``data``; never the other
way, and parts of one rank never import each other). Every import counts, function-level ones
included; the repository's ``pipeline/`` and ``cli/`` folders are the ``acbins.pipeline`` and
``acbins.cli`` packages.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

# part -> layer; a part is the first name under ``acbins`` (a module or a subpackage)
LAYERS: dict[str, int] = {
    **dict.fromkeys(
        ("__init__", "conventions", "se3", "bins", "errors", "gripper", "seeds", "progress",
         "label_kernel", "outputs"),
        0,
    ),
    **dict.fromkeys(("sources", "render", "sim", "grasps", "synth"), 1),
    "store": 2,
    **dict.fromkeys(("model", "data", "viz", "curate"), 3),
    **dict.fromkeys(("pipeline", "evaluate", "pick"), 4),
    "cli": 5,
}  # fmt: skip
# part -> rank within its layer, for the layers that have an order: a part imports only parts
# of a lower rank in its own layer
ORDER: dict[str, int] = {
    **dict.fromkeys(("__init__", "conventions", "errors", "seeds", "progress"), 0),
    **dict.fromkeys(("se3", "outputs"), 1),
    **dict.fromkeys(("bins", "gripper"), 2),
    "label_kernel": 3,
    **dict.fromkeys(("sources", "render", "sim"), 0),
    "grasps": 1,
    "synth": 2,
    "data": 0,
    **dict.fromkeys(("model", "viz", "curate"), 1),
}  # fmt: skip
FORBIDDEN = {
    ("pipeline", "evaluate"), ("evaluate", "pipeline"),
    ("pipeline", "model"), ("pipeline", "data"),
    # pick sits beside evaluate and reuses its pure helpers (baselines, intervals, the samples
    # format); the pipeline runs pick's trials as Dask tasks; neither goes back
    ("evaluate", "pick"), ("pick", "pipeline"),
}  # fmt: skip
FOLDERS = {"acbins": "acbins", "pipeline": "acbins.pipeline", "cli": "acbins.cli"}


@dataclass(frozen=True)
class Arrow:
    """``source`` (file) imports ``target`` (module) against the rule, and why."""

    source: str
    line: int
    target: str
    why: str


def module_name(root: Path, path: Path) -> str:
    """``acbins.x.y`` of a file under ``root``'s acbins/, pipeline/ or cli/ folder."""
    rel = path.relative_to(root)
    prefix = FOLDERS[rel.parts[0]]
    parts = [*prefix.split("."), *rel.parts[1:]]
    parts[-1] = parts[-1].removesuffix(".py")
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def part_of(module: str) -> str | None:
    """The part (``store``, ``cli``, ``__init__`` for ``acbins`` itself) of an acbins module,
    None for another package."""
    names = module.split(".")
    if names[0] != "acbins":
        return None
    return names[1] if len(names) > 1 else "__init__"


def imported(tree: ast.AST, module: str, is_package: bool) -> list[tuple[int, str]]:
    """``(line, module)`` of every import in ``tree`` (``from acbins import se3`` gives
    ``acbins.se3``; relative imports resolved against ``module``)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".")
                if not is_package:
                    anchor = anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            if base == "acbins":
                out += [(node.lineno, f"acbins.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, base))
    return out


def _is_part(root: Path, name: str) -> bool:
    pkg = root / "acbins"
    return name in ("pipeline", "cli") or (pkg / f"{name}.py").is_file() or (pkg / name).is_dir()


def violations(root: Path) -> list[Arrow]:
    """Every import against the rule in the tree at ``root`` (acbins/, pipeline/, cli/)."""
    out = []
    for folder in FOLDERS:
        for path in sorted((root / folder).rglob("*.py")):
            module = module_name(root, path)
            src = part_of(module)
            rel = str(path.relative_to(root))
            if src not in LAYERS:
                out.append(Arrow(rel, 0, module, f"part {src!r} has no layer in the rule"))
                continue
            tree = ast.parse(path.read_text(), filename=str(path))
            for line, target in imported(tree, module, path.name == "__init__.py"):
                dst = part_of(target)
                if dst is not None and not _is_part(root, dst):
                    dst = "__init__"  # a name defined in acbins/__init__.py (__version__)
                if dst is None or dst == src:
                    continue
                if dst not in LAYERS:
                    out.append(Arrow(rel, line, target, f"part {dst!r} has no layer in the rule"))
                elif LAYERS[dst] > LAYERS[src]:
                    out.append(Arrow(rel, line, target, f"{src} (layer {LAYERS[src]}) imports "
                                     f"{dst} (layer {LAYERS[dst]}), a higher layer"))  # fmt: skip
                elif (src, dst) in FORBIDDEN:
                    out.append(Arrow(rel, line, target, f"{src} never imports {dst}"))
                elif (LAYERS[dst] == LAYERS[src] and src in ORDER and dst in ORDER
                      and ORDER[dst] >= ORDER[src]):
                    out.append(Arrow(rel, line, target, f"{src} (rank {ORDER[src]} of layer "
                                     f"{LAYERS[src]}) imports {dst} (rank {ORDER[dst]}), not "
                                     "before it"))  # fmt: skip
    return out
