"""The import rule (tests/import_rule.py, DESIGN.md) holds for the whole code base, and the
check catches an arrow against it."""

from __future__ import annotations

from conftest import ROOT
from import_rule import violations


def test_no_import_runs_against_the_rule():
    bad = violations(ROOT)
    assert not bad, "imports against the rule:\n" + "\n".join(
        f"  {a.source}:{a.line} imports {a.target}: {a.why}" for a in bad
    )


def _tree(tmp_path, files: dict[str, str]):
    for rel, text in {"acbins/__init__.py": "", "pipeline/__init__.py": "",
                      "cli/__init__.py": "", **files}.items():  # fmt: skip
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return tmp_path


def test_the_check_catches_upward_and_forbidden_arrows_even_inside_functions(tmp_path):
    root = _tree(tmp_path, {
        "acbins/store/__init__.py": "",
        "acbins/store/x.py": "def f():\n    from acbins.cli.console import console\n",
        "acbins/data.py": "from acbins.pipeline import label\n",
        "pipeline/render.py": "import acbins.model.cvae\n",
        "pipeline/label.py": "from acbins import bins\nfrom acbins.store import x\n",
        "acbins/model/__init__.py": "",
        "acbins/model/y.py": "from . import z\nfrom ..store import x\n",
        "acbins/newpart.py": "",
        "acbins/sources/__init__.py": "from acbins.grasps import oracle\n",
        "acbins/grasps/__init__.py": "from acbins import sources\n",
        "acbins/model/w.py": "import acbins.viz\n", "acbins/viz/__init__.py": "",
    })  # fmt: skip
    got = {(a.source, a.target) for a in violations(root)}
    assert ("acbins/store/x.py", "acbins.cli.console") in got  # function-level, upward
    assert ("acbins/data.py", "acbins.pipeline") in got  # acbins/ never imports the pipeline
    assert ("pipeline/render.py", "acbins.model.cvae") in got  # pipeline never imports model
    assert ("acbins/newpart.py", "acbins.newpart") in got  # a part the rule does not place
    assert ("acbins/sources/__init__.py", "acbins.grasps") in got  # later in its layer's order
    assert ("acbins/model/w.py", "acbins.viz") in got  # one rank: neither imports the other
    # allowed: downward arrows, relative imports inside a package and into a lower layer
    assert not {s for s, _ in got} & {"pipeline/label.py", "acbins/model/y.py",
                                      "acbins/grasps/__init__.py"}  # fmt: skip


def test_the_check_reads_relative_imports(tmp_path):
    root = _tree(tmp_path, {
        "acbins/store/__init__.py": "", "acbins/store/x.py": "from .. import cli\n",
    })  # fmt: skip
    assert [a.target for a in violations(root) if a.source == "acbins/store/x.py"] == ["acbins.cli"]
