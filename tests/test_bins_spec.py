"""One spelling of a bin resolution: BinSpec's parser, formatter and validation are the only
ones, used by the store schema and the labeller alike."""

from __future__ import annotations

import pytest

from acbins.bins import BinSpec
from acbins.pipeline.label import LabelError, bin_spec
from acbins.store.schema import LabelSpec

BAD = ["y08p4", "y8p04", " y8p4", "y8p4 ", "y0p4", "Y8P4", "y-8p4", "8x4"]


@pytest.mark.parametrize("name", BAD)
def test_every_other_spelling_is_refused_everywhere(name):
    with pytest.raises(ValueError):
        BinSpec.parse(name)
    with pytest.raises(ValueError):
        LabelSpec(name=name, n_yaw=8, n_pitch=4)


def test_name_and_parse_are_inverse():
    for ny, np_ in ((1, 1), (8, 4), (16, 8), (255, 255)):
        spec = BinSpec(ny, np_)
        assert BinSpec.parse(spec.name) == spec and LabelSpec.of(spec).bins == spec


def test_the_labeller_uses_binspecs_validation():
    assert bin_spec(8, 4) == BinSpec(8, 4)
    for ny, np_ in ((0, 4), (8, 256), (True, 4), (8.0, 4)):
        with pytest.raises(LabelError):
            bin_spec(ny, np_)
