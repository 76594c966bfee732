"""The sky at arbitrary points: equals the atlas at road nodes, flags points in buildings."""

import csv

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.points import PointsError, read_points, sky_at_points
from pipeline.runner import Runner
from stages.atlas import compute, sky_fractions
from tests.conftest import ROOT

HELSINKI = ROOT / "data/scenarios/helsinki.toml"


def test_points_equal_the_atlas_at_road_nodes_and_flag_buildings(tmp_path, capsys):
    runner = Runner(load_config(HELSINKI), tmp_path / "cache", echo=lambda s: None)
    nodes, city = runner.artifact("nodes"), runner.artifact("city")
    picks = nodes.nodes.iloc[[10, 500, 1200]]
    inside = city.buildings.geometry.iloc[0].representative_point()
    lon_in, lat_in = city.frame.map_lonlat(inside.x, inside.y)
    pts = tmp_path / "pts.csv"
    rows = [f"{r.lat_deg},{r.lon_deg},node {i}" for i, r in zip(picks.index, picks.itertuples(),
                                                                 strict=True)]
    pts.write_text("lat,lon,name\n" + "\n".join(rows) + f"\n{lat_in},{lon_in},in a building\n")
    table = sky_at_points(runner, pts, tmp_path / "out")
    got = list(csv.DictReader(table.read_text().splitlines()))
    # the atlas at those road nodes (their stored ENU positions, antenna height included)
    ref = sky_fractions(compute(runner.artifact("scene").build_bvh(),
                                nodes.enu_m[picks.index]))
    for k in range(3):
        assert got[k]["inside_building"] == "False"
        for key in ref:
            assert float(got[k][key]) == pytest.approx(ref[key][k], abs=1e-4)
    assert got[3]["inside_building"] == "True" and float(got[3]["blocked_fraction"]) == 1.0
    assert "1 of 4 points lie inside a building footprint" in capsys.readouterr().out
    assert len(list((tmp_path / "out").glob("sky_*.png"))) == 4
    # the trip window's integrity at those nodes: the integrity stage's own rows (HPL to 0.2 %:
    # the stage reads the stored atlas, excess in cm and losses in 0.05 / 0.2 dB steps)
    integ = runner.artifact("integrity")
    epochs = list(csv.DictReader((tmp_path / "out" / "points_epochs.csv").read_text()
                                 .splitlines()))
    t = integ.hpl_m.shape[1]
    assert len(epochs) == 4 * t
    for k, node in enumerate(picks.index):
        rows = epochs[k * t:(k + 1) * t]
        hpl = np.array([float(r["hpl_m"]) for r in rows])
        assert hpl == pytest.approx(integ.hpl_m[node], rel=2e-3, nan_ok=True)
        assert [r["fault"] == "1" for r in rows] == list(integ.fault[node])
        assert [int(r["n_gnss_los"]) for r in rows] == list(integ.n_gnss_los[node])
        assert float(got[k]["fault_share"]) == pytest.approx(integ.fault[node].mean(), abs=1e-4)
    import json

    features = json.loads((tmp_path / "out" / "points.geojson").read_text())["features"]
    assert [f["properties"]["name"] for f in features][-1] == "in a building"
    assert features[0]["geometry"]["coordinates"] == pytest.approx(
        [picks.iloc[0].lon_deg, picks.iloc[0].lat_deg])


def test_bad_points_files_name_the_line(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("lat,lon\n60.17,24.94\n60.17,east\n")
    with pytest.raises(PointsError, match="p.csv: line 3: lat, lon and height_m must be numbers"):
        read_points(p, 1.5)
    p.write_text("x,y\n1,2\n")
    with pytest.raises(PointsError, match="expected a header with lat,lon"):
        read_points(p, 1.5)
    p.write_text("lat,lon,height_m\n95,24.9,1.5\n")
    with pytest.raises(PointsError, match="line 2: 95.0, 24.9, 1.5 m is out of range"):
        read_points(p, 1.5)
    assert np.allclose(read_points(_ok(tmp_path), 2.0)[0], [[60.17, 24.94, 2.0]])


def _ok(tmp_path):
    p = tmp_path / "ok.csv"
    p.write_text("lat,lon\n60.17,24.94\n")
    return p


def test_points_from_a_projected_gis_file(tmp_path):
    """A GeoPackage of points in UTM 35N (EPSG:32635): the same lat/lon as written, heights and
    names kept; a line in it is an error naming the row."""
    import geopandas as gpd
    import shapely

    lonlat = gpd.GeoSeries([shapely.Point(24.94, 60.17), shapely.Point(24.95, 60.168)],
                           crs="EPSG:4326")
    utm = gpd.GeoDataFrame({"height_m": [2.0, 5.0], "name": ["a", "b"]},
                           geometry=lonlat.to_crs("EPSG:32635"))
    path = tmp_path / "pts.gpkg"
    utm.to_file(path)
    pts, names = read_points(path, 1.5)
    assert names == ["a", "b"]
    assert pts == pytest.approx(np.array([[60.17, 24.94, 2.0], [60.168, 24.95, 5.0]]), abs=1e-7)
    bad = gpd.GeoDataFrame(geometry=[shapely.Point(0, 0), shapely.LineString([(0, 0), (1, 1)])],
                           crs="EPSG:4326")
    bad.to_file(tmp_path / "bad.geojson")
    with pytest.raises(PointsError, match="bad.geojson: row 2 is not a point"):
        read_points(tmp_path / "bad.geojson", 1.5)


def test_sky_fractions_of_a_hand_built_atlas():
    from stages.atlas import Atlas, SkyGrid

    grid = SkyGrid(90.0, 42.5, 5.0)  # 4 azimuths × 2 elevations = 8 cells
    los = np.zeros((2, 2, 4), bool)
    los[0, 1, :] = True  # node 0: upper row clear (4 of 8)
    excess = np.full((2, 2, 4), np.nan, np.float32)
    excess[0, 0, 0] = 3.0  # node 0: one reflected-only cell
    excess[0, 1, 1] = 2.0  # ...and one reflection in a LOS cell (not "reflected only")
    excess[1, :, :2] = 5.0  # node 1: all blocked, 4 with reflections
    loss = np.zeros_like(excess)
    f = sky_fractions(Atlas(grid, los, excess, loss, loss, loss))
    assert f["los_fraction"] == pytest.approx([0.5, 0.0])
    assert f["reflected_only_fraction"] == pytest.approx([1 / 8, 0.5])
    assert f["blocked_fraction"] == pytest.approx([3 / 8, 0.5])
