"""End to end: the demo from an empty cache with both receivers, its reuse, a changed
departure, the HTML report."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from tests.conftest import ROOT

FILES = ("route.json", "table.md", "table.csv", "paths.geojson", "report.html", "profiles.png",
         "map.png", "sky.png", "run.json", "sweep.json", "sweep.csv", "sweep.png",
         "integrity_map.geojson", "integrity_map.parquet", "integrity_map.png", "frontier.png")
STAGES = ("city", "scene", "nodes", "sky", "atlas", "lte", "integrity", "route", "report")


def _demo(cache, workdir, *extra):
    cmd = [sys.executable, "-m", "pipeline", "demo", "--scenario",
           str(ROOT / "data/scenarios/helsinki.toml"), "--cache", str(cache), *extra]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


SECOND = "— second receiver:"


def _status(stdout: str) -> tuple[dict, dict]:
    """Each stage's status for the scenario's receiver and for the second one."""
    first, _, second = stdout.partition(SECOND)
    return tuple({line.split()[0]: line.split()[1] for line in part.splitlines()
                  if line.split() and line.split()[0] in STAGES} for part in (first, second))


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    work = tmp_path_factory.mktemp("demo")
    first = _demo(work / "cache", work)
    return work, first


@pytest.mark.slow
def test_demo_produces_every_file(demo_run):
    work, first = demo_run
    seed, multi = _status(first)
    assert set(seed.values()) == {"ran"} and set(seed) == set(STAGES)
    # the second receiver reuses the city, atlas and LTE: only sky onwards differ
    assert {s for s, v in multi.items() if v == "ran"} == {"sky", "integrity", "route", "report"}
    assert {s for s, v in multi.items() if v == "reused"} == set(STAGES) - {
        "sky", "integrity", "route", "report"}
    compared = (work / "reports/helsinki/receivers.md").read_text()
    assert "GPS + LTE (the seed's receiver)" in compared
    assert "GPS + Galileo + BeiDou + GLONASS + QZSS + LTE" in compared
    assert compared.count("| path 1 (shortest) |") == 2  # both Table 2s
    assert (work / "reports/helsinki-gnss/report.html").stat().st_size > 0
    assert "full report" in (work / "reports/helsinki/receivers.html").read_text()
    gnss = json.loads((work / "reports/helsinki-gnss/run.json").read_text())
    assert gnss["config"]["gnss"]["constellations"] == ["G", "E", "C", "R", "J"]
    report = work / "reports/helsinki"
    for name in FILES:
        assert (report / name).stat().st_size > 0, name
    route = json.loads((report / "route.json").read_text())
    assert {"optimal", "candidates", "departure_utc", "scenario", "frontier"} <= set(route)
    assert {"min_fault_max", "min_hal_m", "pareto", "proven"} <= set(route["frontier"])
    sweep = json.loads((report / "sweep.json").read_text())
    assert len(sweep["rows"]) == 1 and "best" in sweep  # the seed's single departure
    points = json.loads((report / "integrity_map.geojson").read_text())["features"]
    assert len(points) == 1607 and {"hpl_median_m", "faulty_fraction"} <= set(
        points[0]["properties"])
    assert len(route["candidates"]) == 4 and route["candidates"][0]["shortest"]
    # the candidates really differ
    edge_sets = [{tuple(e) for e in c["edges"]} for c in route["candidates"]]
    assert len({frozenset(s) for s in edge_sets}) == 4
    html = (report / "report.html").read_text()
    import re

    # offline: nothing is loaded from elsewhere (plotly.js and the PNGs are inline)
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=[\"']?https?:", html)
    assert "<script" in html and "route-table" in html and "data:image/png;base64," in html
    run = json.loads((report / "run.json").read_text())
    assert run["versions"]["numpy"] and "integrity" in run["stages"]
    assert "| path |" in first  # the table is printed


@pytest.mark.slow
def test_second_demo_reuses_and_new_departure_reruns_only_what_depends(demo_run):
    work, _ = demo_run
    for receiver in _status(_demo(work / "cache", work)):
        assert set(receiver.values()) == {"reused"}
    later = _status(_demo(work / "cache", work, "--set", "trip.departure_utc=2020-12-01T16:40:00Z"))
    for receiver in later:
        assert {s for s, v in receiver.items() if v == "ran"} == {"sky", "integrity", "route",
                                                                  "report"}


@pytest.mark.slow
def test_report_renders_in_headless_chromium(demo_run, tmp_path):
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        if os.environ.get("CI"):
            pytest.fail("CI: chromium is missing (make setup installs it)")
        pytest.skip("chromium not installed")
    work, _ = demo_run
    page = (work / "reports/helsinki/report.html").resolve().as_uri()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=15000"]
    dom = subprocess.run([browser, *flags, "--dump-dom", page], capture_output=True, text=True,
                         timeout=120).stdout
    assert "main-svg" in dom, "plotly did not render the map (offline)"
    assert 'id="epoch-map"' in dom and "slider-container" in dom  # the epoch-slider map
    assert dom.count("<tr>") >= 5  # header + 4 candidates at least
    shot = tmp_path / "report.png"
    subprocess.run([browser, *flags, "--window-size=1280,2200", f"--screenshot={shot}", page],
                   capture_output=True, timeout=120)
    from PIL import Image

    img = Image.open(shot).convert("RGB")
    colours = len(set(img.resize((320, 550)).getdata()))
    assert colours > 50, "the screenshot is blank"
