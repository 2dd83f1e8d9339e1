"""Flat options (``build_config``, ``stabilize(**options)``) take values of their setting's kind.

Text from a file or the environment is read as the number or yes/no it
spells; anything else is refused with a one-line OptionError naming the
option, never a TypeError from deep inside.
"""

from __future__ import annotations

import math

import pytest

from steadyframe.config import build_config
from steadyframe.types import OptionError


def test_text_numbers_and_yes_no_read_as_typed_values():
    cfg = build_config(radius="45", max_zoom="1.3", clahe="yes")
    assert cfg.smooth.radius == 45 and isinstance(cfg.smooth.radius, int)
    assert cfg.render.max_zoom == pytest.approx(1.3)
    assert cfg.analysis.clahe is True
    assert build_config(clahe="off").analysis.clahe is False
    # a whole float is a whole number; typed values pass through unchanged
    assert build_config(radius=45.0).smooth.radius == 45
    assert build_config(radius=12, max_zoom=2).render.max_zoom == 2


@pytest.mark.parametrize("options, words", [
    (dict(radius="abc"), "option 'radius' must be a whole number, got 'abc'"),
    (dict(radius=4.5), "option 'radius' must be a whole number, got 4.5"),
    (dict(radius=math.inf), "option 'radius' must be a whole number"),
    (dict(radius=True), "option 'radius' must be a whole number, got True"),
    (dict(max_zoom=[1.2]), "option 'max_zoom' must be a number, got [1.2]"),
    (dict(clahe="maybe"), "option 'clahe' must be true or false, got 'maybe'"),
    (dict(clahe=2), "option 'clahe' must be true or false, got 2"),
])
def test_values_of_the_wrong_kind_are_refused_by_name(options, words):
    with pytest.raises(OptionError) as e:
        build_config(**options)
    assert words in str(e.value)
    assert "\n" not in str(e.value)


def test_range_checks_still_apply_to_text_values():
    with pytest.raises(OptionError, match=r"max zoom must be in \[1, 4\], got 0.5"):
        build_config(max_zoom="0.5")
