"""Schema models of the store and the committed JSON Schema files."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from acbins import conventions
from acbins.bins import BinSpec
from acbins.store import schema
from acbins.store.schema import (
    Counts,
    IntrinsicsModel,
    LabelSpec,
    RenderSettings,
    RootAttrs,
    parse_version,
    strip_unknown,
)

SCHEMAS = Path(__file__).resolve().parents[1] / "schemas"


def _root(**over) -> RootAttrs:
    s = RenderSettings(views=4, grasps=5, points=16)
    kw = dict(
        intrinsics=IntrinsicsModel.from_settings(s),
        settings=s,
        code_version="0.1.0",
        counts=Counts(objects=3, views=4, grasps=5, points=16),
        created=datetime(2026, 1, 1, tzinfo=UTC),
    )
    kw.update(over)
    return RootAttrs(**kw)


def test_committed_schema_files_match_the_models():
    generated = schema.json_schemas()
    committed = {p.name: p.read_text(encoding="utf-8") for p in SCHEMAS.glob("*.json")}
    assert set(committed) == set(generated), "schemas/ holds other files than the models make"
    for name, text in generated.items():
        assert committed[name] == text, (
            f"schemas/{name} drifted from the code; regenerate with "
            "acbins.store.schema.write_json_schemas('schemas')"
        )


def test_write_json_schemas_writes_valid_json(tmp_path):
    paths = schema.write_json_schemas(tmp_path / "out")
    assert {p.name for p in paths} == set(schema.SCHEMA_FILES)
    store = json.loads((tmp_path / "out" / "store-1.json").read_text())
    assert store["$schema"] == schema.SCHEMA_DIALECT
    assert {"format_version", "settings", "counts", "intrinsics"} <= set(store["properties"])


def test_root_defaults_record_conventions_and_version():
    r = _root()
    assert r.format_version == schema.FORMAT_VERSION == "1.3.0"
    assert r.conventions == conventions.record()
    again = RootAttrs.model_validate(r.model_dump(mode="json"))
    assert again == r


def test_intrinsics_from_settings_use_conventions():
    i = IntrinsicsModel.from_settings(RenderSettings())
    assert i.fx == pytest.approx(746.41, abs=0.01)
    assert (i.cx, i.cy, i.width, i.height) == (200.0, 200.0, 400, 400)


def test_counts_must_match_settings():
    with pytest.raises(ValidationError, match="do not match"):
        _root(counts=Counts(objects=3, views=5, grasps=5, points=16))


def test_unknown_settings_are_refused():
    with pytest.raises(ValidationError):
        RenderSettings(veiws=3)


def test_distance_must_be_ordered():
    with pytest.raises(ValidationError, match="lo <= hi"):
        RenderSettings(distance=(0.9, 0.7))


def test_strip_unknown_drops_newer_fields_recursively():
    d = _root().model_dump(mode="json")
    d["future"] = 1
    d["settings"]["future_setting"] = "x"
    with pytest.raises(ValidationError):
        RootAttrs.model_validate(d)
    assert RootAttrs.model_validate(strip_unknown(RootAttrs, d)) == _root()


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 255), st.integers(1, 255))
def test_spec_name_round_trips(ny, np_):
    s = LabelSpec.of(BinSpec(ny, np_))
    assert (s.n_yaw, s.n_pitch) == (ny, np_) and BinSpec.parse(s.name) == s.bins


def test_spec_names_past_uint8_are_refused():
    with pytest.raises(ValueError, match="uint8"):
        LabelSpec.of(BinSpec(256, 4))


@pytest.mark.parametrize("bad", ["y0p4", "p4y8", "y8", "y8p4x", "Y8P4", "y-1p2"])
def test_bad_spec_names_are_refused(bad):
    with pytest.raises(ValueError, match="y8p4"):
        BinSpec.parse(bad)


def test_label_spec_of_a_resolution():
    s = LabelSpec.of(BinSpec.parse("y16p8"), {"note": "gt"})
    assert (s.n_yaw, s.n_pitch, s.yaw_convention) == (16, 8, conventions.YAW_CONVENTION)
    assert s.attrs == {"note": "gt"}


def test_parse_version():
    assert parse_version("1.10.3") == (1, 10, 3)
    with pytest.raises(ValueError, match="semantic"):
        parse_version("1.0")
