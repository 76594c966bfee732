"""Buildings from GIS files: any CRS, PLATEAU / Overture columns, unknown markers."""

import numpy as np
import pytest
import shapely

from stages.city import CityError, build_city
from stages.gis import read_building_file


def _export(city, tmp_path, name, columns, crs="EPSG:3067"):
    """The city's own footprints written as a GIS file in another CRS, with columns."""
    import geopandas as gpd

    b = city.buildings
    lonlat = shapely.transform(b.geometry.to_numpy(), lambda xy: np.column_stack(
        city.frame.map_lonlat(xy[:, 0], xy[:, 1])))
    out = gpd.GeoDataFrame(columns, geometry=lonlat, crs="EPSG:4326").to_crs(crs)
    path = tmp_path / name
    if name.endswith(".parquet"):
        out.to_parquet(path)
    else:
        out.to_file(path)
    return path


def test_plateau_style_geopackage_replaces_the_osm_buildings(helsinki_city, helsinki_pbf,
                                                               tmp_path):
    b = helsinki_city.buildings
    measured = b["height_m"].to_numpy() + 1.25
    measured[::10] = -9999.0  # PLATEAU's unknown marker
    gpkg = _export(helsinki_city, tmp_path, "bldg.gpkg", {"measuredHeight": measured})
    center = (helsinki_city.frame.lat0_deg, helsinki_city.frame.lon0_deg)
    city = build_city(helsinki_pbf, center, buildings_file=gpkg)
    assert len(city.buildings) == len(b)
    assert city.counts["gis_unknown_values"] == len(measured[::10])
    assert city.counts["gis_columns"] == {"height": "measuredHeight"}
    known = measured != -9999.0
    np.testing.assert_allclose(city.buildings["height_m"].to_numpy()[known], measured[known])
    assert (city.buildings["height_source"].to_numpy()[~known] != "height_tag").all()
    # footprints survive EPSG:3067 → lon/lat → the local map to a centimetre
    moved = shapely.hausdorff_distance(city.buildings.geometry.to_numpy(), b.geometry.to_numpy())
    assert np.max(moved) < 0.01
    assert city.graph.number_of_nodes() == helsinki_city.graph.number_of_nodes()  # OSM roads


def test_overture_style_geoparquet_with_base_heights(helsinki_city, helsinki_pbf, tmp_path):
    n = len(helsinki_city.buildings)
    floors = np.full(n, 4.0)
    height = np.full(n, np.nan)
    height[:5] = 30.0
    base = np.zeros(n)
    base[:5] = 6.0  # raised: a deck 6 m up
    path = _export(helsinki_city, tmp_path, "ov.parquet",
                   {"height": height, "min_height": base, "num_floors": floors}, "EPSG:4326")
    center = (helsinki_city.frame.lat0_deg, helsinki_city.frame.lon0_deg)
    city = build_city(helsinki_pbf, center, level_height_m=3.0, buildings_file=path)
    got = city.buildings
    np.testing.assert_allclose(got["height_m"].to_numpy()[:5], 30.0)
    np.testing.assert_allclose(got["base_m"].to_numpy()[:5], 6.0)
    np.testing.assert_allclose(got["height_m"].to_numpy()[5:], 12.0)  # 4 floors × 3 m


def test_bad_building_files_are_errors_naming_them(helsinki_city, helsinki_pbf, tmp_path):
    import geopandas as gpd

    plain = tmp_path / "nocrs.shp"  # a Shapefile without its .prj
    with pytest.warns(UserWarning, match="crs"):
        gpd.GeoDataFrame({"height": [10.0]}, geometry=[shapely.box(0, 0, 1, 1)]).to_file(plain)
    with pytest.raises(CityError, match="nocrs.shp: the building file has no CRS"):
        build_city(helsinki_pbf, buildings_file=plain)
    path = _export(helsinki_city, tmp_path, "b.gpkg", {"h": helsinki_city.buildings["height_m"]})
    with pytest.raises(ValueError, match=r"b.gpkg: no column 'hgt' for the height \(columns: h"):
        read_building_file(path, height_column="hgt")
    junk = tmp_path / "junk.gpkg"
    junk.write_bytes(b"not a geopackage")
    with pytest.raises(CityError, match="junk.gpkg: cannot read the building file"):
        build_city(helsinki_pbf, buildings_file=junk)


def test_building_file_enters_the_city_key_by_content(helsinki_city, tmp_path):
    import shutil

    from pipeline.config import load_config
    from pipeline.runner import stage_keys
    from tests.conftest import ROOT

    scenario = ROOT / "data/scenarios/helsinki.toml"
    gpkg = _export(helsinki_city, tmp_path, "a.gpkg", {"height": helsinki_city.buildings[
        "height_m"]})
    copy = tmp_path / "elsewhere.gpkg"
    shutil.copy(gpkg, copy)
    keys = [stage_keys(load_config(scenario, over), ["city"])["city"] for over in (
        [], [f'area.buildings="{gpkg}"'], [f'area.buildings="{copy}"'])]
    assert keys[0] != keys[1] == keys[2]
