"""The city stage's building height rules (DESIGN.md §3 "city"), in order; the rule that applied
is kept per building:

``height_tag``     the ``height`` tag ("12", "12 m", "40'", "12;15" → the largest value)
``levels``         ``building:levels`` × level height (3.0 m) + roof (``roof:height`` or
                   ``roof:levels`` × level height, else 0)
``type_default``   a default number of levels by building type (:data:`TYPE_DEFAULT_LEVELS`)
``default``        the default number of levels: given, or (``None``) the median
                   ``building:levels`` of the file's tagged buildings — the local building
                   stock is the best guess for its untagged neighbours (3 if < 10 are tagged)

The base of the extrusion is ``min_height`` (or ``building:min_level`` × level height), else 0;
a default height is added on top of the base ("min_height-aware").
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

LEVEL_HEIGHT_M = 3.0
DEFAULT_LEVELS = 3.0
# Small structures are single-storey, houses two; everything else falls to DEFAULT_LEVELS.
TYPE_DEFAULT_LEVELS = {
    "garage": 1.0, "garages": 1.0, "shed": 1.0, "carport": 1.0, "hut": 1.0, "kiosk": 1.0,
    "roof": 1.0, "service": 1.0, "transformer_tower": 1.0, "toilets": 1.0, "cabin": 1.0,
    "house": 2.0, "detached": 2.0, "semidetached_house": 2.0, "bungalow": 1.0, "terrace": 2.0,
}
FEET_M = 0.3048


def parse_height_m(value) -> float | None:
    """Height in metres from an OSM ``height``-like tag value.

    Accepts "12", "12.5", "12,5", "12 m", "12m", "40'", "40 ft", "12'6\"", and lists "3;5" (the
    largest value: a building is as tall as its tallest part).

    Parameters
    ----------
    value : object
        The tag value (str, number or None).

    Returns
    -------
    float or None
        Metres; None when unparseable, non-positive or non-finite.
    """
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return None
    if isinstance(value, int | float):
        return float(value) if value > 0 else None
    parts = [p for p in str(value).split(";") if p.strip()]
    heights = [h for h in (_parse_single_height(p) for p in parts) if h is not None]
    return max(heights) if heights else None


_FEET_INCHES = re.compile(r"^(\d+(?:\.\d+)?)\s*(?:'|ft|feet)\s*(?:(\d+(?:\.\d+)?)\s*(?:\"|in))?$")
_METRES = re.compile(r"^(\d+(?:\.\d+)?)\s*(?:m|meters?|metres?)?$")


def _parse_single_height(text: str) -> float | None:
    s = text.strip().lower().replace(",", ".")
    if m := _FEET_INCHES.match(s):
        h = float(m.group(1)) * FEET_M + float(m.group(2) or 0.0) * FEET_M / 12.0
    elif m := _METRES.match(s):
        h = float(m.group(1))
    else:
        return None
    return h if h > 0 else None


def _parse_levels(value) -> float | None:
    """Number of levels from a ``building:levels``-like value ("5", "5.5", "3;4" → 4)."""
    return parse_height_m(value)  # same grammar without units; "5 m" levels are rare


def building_heights(
    tags: pd.DataFrame,
    level_height_m: float = LEVEL_HEIGHT_M,
    default_levels: float | None = DEFAULT_LEVELS,
) -> pd.DataFrame:
    """Top height, base height and rule name per building, from its OSM tags.

    Parameters
    ----------
    tags : DataFrame
        One row per building with any of the columns ``height``, ``building:levels``,
        ``roof:height``, ``roof:levels``, ``min_height``, ``building:min_level``, ``building``.

    Returns
    -------
    DataFrame with ``height_m`` (top above ground), ``base_m`` and ``height_source``.
    """
    def col(name):
        return tags[name] if name in tags else pd.Series([None] * len(tags), index=tags.index)

    height = col("height").map(parse_height_m)
    levels = col("building:levels").map(_parse_levels)
    roof = col("roof:height").map(parse_height_m)
    roof = roof.fillna(col("roof:levels").map(_parse_levels) * level_height_m).fillna(0.0)
    base = col("min_height").map(parse_height_m)
    base = base.fillna(col("building:min_level").map(_parse_levels) * level_height_m)
    base = base.fillna(0.0).astype(float)
    kind = col("building").fillna("yes").astype(str)
    type_levels = kind.map(TYPE_DEFAULT_LEVELS)
    if default_levels is None:
        tagged = levels.dropna()
        default_levels = float(tagged.median()) if len(tagged) >= 10 else DEFAULT_LEVELS

    out = pd.DataFrame(index=tags.index)
    out["height_source"] = np.select(
        [height.notna(), levels.notna(), type_levels.notna()],
        ["height_tag", "levels", "type_default"], "default")
    from_levels = levels * level_height_m + roof
    from_default = base + type_levels.fillna(default_levels) * level_height_m
    out["height_m"] = height.fillna(from_levels).fillna(from_default).astype(float)
    out["base_m"] = base
    out.attrs["default_levels"] = default_levels
    return out
