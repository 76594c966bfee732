"""The Andorra (Encamp) terrain scenario end to end on the shared OSM extract and SRTM tile:
the road antennas ride the DEM, base stations stand above it, terrain masks the valley's sky."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import ConfigError, load_config
from pipeline.runner import Runner
from stages.terrain import read_dem
from tests.conftest import ROOT, shared_file

ANDORRA = ROOT / "data/scenarios/andorra.toml"


@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    shared_file("osm/andorra.osm.pbf")
    shared_file("dem/N42E001.hgt.zip")
    r = Runner(load_config(ANDORRA), tmp_path_factory.mktemp("cache"), echo=lambda s: None)
    r.run("route")
    return r


@pytest.mark.slow
def test_nodes_and_base_stations_stand_on_the_dem(runner):
    dem = read_dem(shared_file("dem/N42E001.hgt.zip"))
    nodes = runner.artifact("nodes").nodes
    # the mesh's triangles vs the DEM's bilinear surface: within a few metres on 90 m posts
    dem_h = dem.height_at(nodes["lat_deg"], nodes["lon_deg"])
    assert np.median(np.abs(nodes["ground_m"] - dem_h)) < 2.0
    assert np.all(np.abs(nodes["ground_m"] - dem_h) < 25.0)
    assert np.allclose(nodes["up_m"] - nodes["ground_m"], 1.5)
    assert 1150 < nodes["ground_m"].min() and nodes["ground_m"].max() < 1600  # the valley
    lte = runner.artifact("lte")
    import zarr

    attrs = zarr.open_group(lte.zarr_path, mode="r").attrs
    site_h = dem.height_at(np.array(attrs["bs_lat_deg"]), np.array(attrs["bs_lon_deg"]))
    heights = np.array([30.0, 30.0, 12.0, 12.0])  # data/cells/andorra_sample.csv
    assert np.abs(lte.bs_enu_m[:, 2] - site_h - heights).max() < 25.0


@pytest.mark.slow
def test_terrain_masks_the_valley_more_than_its_buildings(runner):
    s = runner.reports["terrain"].summary
    assert s["voids_filled"] == 7652 and s["clipped_m"] == 0.0
    atlas = runner.reports["atlas"].summary
    flat = Runner(load_config(ANDORRA, ["area.terrain="]), runner.cache.root,
                  echo=lambda s: None).run("atlas")[-1].summary
    assert atlas["los_fraction"] < flat["los_fraction"] - 0.05


def test_terrain_file_is_checked(tmp_path):
    cfg = load_config(ANDORRA, [f"area.terrain={tmp_path / 'none.hgt'}"])
    with pytest.raises(ConfigError, match="area.terrain: no such file"):
        cfg.input_file("area.terrain")
