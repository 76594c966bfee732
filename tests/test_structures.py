"""Raised structures (bridges, viaducts): slabs that occlude from below and reflect nothing."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import shapely

from pipeline.config import load_config
from pipeline.points import sky_at_points
from pipeline.runner import Runner
from stages.atlas import SkyGrid, blocking_shares, compute
from stages.frames import unit_from_azel
from stages.scene import STRUCTURE, WALL, scene_from_footprints
from tests.conftest import ROOT

DECK = shapely.box(-10, -100, 10, 100)  # 20 m wide, 200 m long, underside 8 m, top 10 m
RX = np.array([[0.0, 0.0, 1.5]])


def test_deck_blocks_exactly_the_sky_its_underside_covers():
    grid = SkyGrid(2.0, 2.0, 5.0)
    scene = scene_from_footprints([DECK], [10.0], base_m=[8.0], structure=[True])
    assert set(np.unique(scene.kind)) == {0, STRUCTURE}  # ground and slab only: no walls
    # truth: the ray from the antenna meets the plane z = 8 m inside the deck's rectangle
    el, az = np.meshgrid(grid.el_deg, grid.az_deg, indexing="ij")
    d = unit_from_azel(az, el)
    t = (8.0 - 1.5) / d[..., 2]
    under = (np.abs(t * d[..., 0]) <= 10.0) & (np.abs(t * d[..., 1]) <= 100.0)
    atlas = compute(scene, RX, 2.0, 2.0, 5.0)
    agree = (~atlas.los[0] == under).mean()
    assert agree > 0.995 and under.mean() > 0.2  # cells on the deck's edge may go either way
    share = blocking_shares(scene, RX, grid)
    assert share["blocked_by_structure_fraction"][0] == pytest.approx(under.mean(), abs=0.005)
    assert share["blocked_by_buildings_fraction"][0] == 0.0
    assert np.isnan(atlas.nlos_excess_m).all()  # the slab's faces reflect nothing
    as_building = scene_from_footprints([DECK], [10.0], base_m=[8.0])
    assert (as_building.kind == WALL).any()
    assert np.isfinite(compute(as_building, RX + [15.0, 0, 0], 2.0, 2.0, 5.0)
                       .nlos_excess_m).any()  # as a building its sides would reflect


def test_structures_file_through_the_pipeline(tmp_path):
    """A viaduct deck from a GeoJSON over a Helsinki road node: counted by the city, a slab in
    the scene, and its share of the sky at that node reported by the point query."""
    helsinki = ROOT / "data/scenarios/helsinki.toml"
    base = Runner(load_config(helsinki), tmp_path / "cache", echo=lambda s: None)
    nodes, frame = base.artifact("nodes").nodes, base.artifact("city").frame
    node = nodes.iloc[700]
    square = shapely.box(node.e_m - 15, node.n_m - 15, node.e_m + 15, node.n_m + 15)
    ring = np.column_stack(frame.map_lonlat(*np.asarray(square.exterior.coords).T))
    deck = tmp_path / "deck.geojson"
    deck.write_text(json.dumps({"type": "FeatureCollection", "features": [{
        "type": "Feature", "properties": {"height": 12.0, "min_height": 9.0},
        "geometry": {"type": "Polygon", "coordinates": [ring.tolist()]}}]}))
    runner = Runner(load_config(helsinki, [f"area.structures={deck}"]), tmp_path / "cache",
                    echo=lambda s: None)
    city = runner.artifact("city")
    assert city.counts["structures"] == 1 and city.buildings["structure"].sum() == 1
    scene = runner.artifact("scene")
    assert (scene.kind == STRUCTURE).sum() > 0
    pts = tmp_path / "pts.csv"
    pts.write_text(f"lat,lon,name\n{node.lat_deg},{node.lon_deg},under the deck\n")
    row = next(csv.DictReader(sky_at_points(runner, pts, tmp_path / "out").read_text()
                              .splitlines()))
    # a 30 m square, underside 7.5 m above the antenna: it covers the sky above 20–27°
    assert float(row["blocked_by_structure_fraction"]) > 0.2
