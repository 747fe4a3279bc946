"""`acbins ls`: one row per object, filters, JSON; hand-computed against the store factory."""

from __future__ import annotations

import json

import pytest
from store_factory import make_store, success_of
from typer.testing import CliRunner

from acbins.cli.app import app
from acbins.store import open_store
from acbins.store.listing import list_objects

runner = CliRunner()


@pytest.fixture
def store(tmp_path):
    # objects: 0 done (view 3 empty), 1 failed, 2 done (test split), 3 pending, 4 done
    return make_store(tmp_path / "s.zarr", n_objects=5, failed=(1,), pending=(3,))


def test_rows_say_what_each_object_is_and_holds(store):
    rows = list_objects(open_store(store.path))
    assert [r.index for r in rows] == [0, 1, 2, 3, 4]
    assert [r.status for r in rows] == ["done", "failed", "done", "pending", "done"]
    assert [r.split for r in rows] == [o.split for o in store.objects]
    assert [r.id for r in rows] == [o.id for o in store.objects]
    assert rows[0].views_with_points == 3 and rows[2].views_with_points == 4
    assert rows[1].views_with_points is None and rows[3].successes is None
    assert rows[4].successes == int(success_of(4, 20).sum())
    assert rows[0].labels == ("y8p4",) and rows[1].labels == ()
    assert rows[1].failure == "render: synthetic failure of object 1"


def test_filters_combine(store):
    s = open_store(store.path)
    assert [r.index for r in list_objects(s, split=["test"])] == [2]
    assert [r.index for r in list_objects(s, status=["done"], split=["train"])] == [0, 4]
    assert [r.index for r in list_objects(s, category=["Mug", "Bowl"])] == [0, 1]
    assert [r.index for r in list_objects(s, ids=[store.objects[3].id])] == [3]
    assert list_objects(s, category=["Nothing"]) == []
    with pytest.raises(ValueError, match="unknown status"):
        list_objects(s, status=["broken"])


def test_the_command_prints_a_table_and_json(store):
    res = runner.invoke(app, ["ls", str(store.path), "--status", "failed"])
    assert res.exit_code == 0, res.output
    assert "1 object" in res.output and "synthetic failure of object 1" in res.output
    res = runner.invoke(app, ["ls", str(store.path), "--json", "--split", "train"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)
    assert [r["index"] for r in rows] == [0, 1, 3, 4]
    assert rows[0]["labels"] == ["y8p4"] and rows[0]["views_with_points"] == 3


def test_the_command_refuses_a_bad_status_and_a_missing_store(store, tmp_path):
    res = runner.invoke(app, ["ls", str(store.path), "--status", "nope"])
    assert res.exit_code == 2 and "unknown status" in res.output
    res = runner.invoke(app, ["ls", str(tmp_path / "missing.zarr")])
    assert res.exit_code != 0
