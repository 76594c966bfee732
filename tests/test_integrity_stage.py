"""The integrity stage end to end on a coarse Helsinki configuration, local and distributed."""

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.runner import Runner
from stages.reception import sigma_gps_m
from tests.conftest import ROOT

COARSE = ["atlas.az_step_deg=3", "atlas.el_step_deg=3", "roads.node_spacing_m=40",
          "lte.max_reflections=1", "lte.rays=20000", "trip.window_s=300",
          "integrity.chunk_nodes=64", "atlas.chunk_nodes=64", "lte.chunk_nodes=64"]


@pytest.fixture(scope="module")
def coarse_cache(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    cfg = load_config(ROOT / "data/scenarios/helsinki.toml", COARSE)
    Runner(cfg, cache, echo=lambda s: None).run("integrity")
    return cfg, cache


def test_stage_outputs_are_consistent(coarse_cache):
    cfg, cache = coarse_cache
    runner = Runner(cfg, cache, echo=lambda s: None)
    reports = runner.run("integrity")
    assert all(r.status == "reused" for r in reports)
    out = runner.artifact("integrity")
    sky = runner.artifact("sky")
    assert out.hpl_m.shape == (len(runner.artifact("nodes").nodes), len(sky.times_utc))
    # a node-epoch is available iff it has ≥ 5 measurements (and a solvable geometry)
    n = out.n_gnss + out.n_lte
    assert np.all(out.available <= (n >= 5)) and np.all(np.isinf(out.hpl_m[~out.available]))
    assert np.all(out.n_gnss <= sky.usable.sum(1)[None, :])
    assert np.all(np.isfinite(out.hpl_m[out.available]))
    assert not out.fault[~out.available].any()


def test_distributed_cluster_gives_identical_results(coarse_cache, tmp_path):
    import distributed  # a declared dependency: never skipped
    cfg, cache = coarse_cache
    local = Runner(cfg, cache, echo=lambda s: None).artifact("integrity")
    # the upstream artifacts are shared; only the integrity stage runs on the cluster
    import shutil

    cache2 = tmp_path / "cache"
    shutil.copytree(cache, cache2, ignore=shutil.ignore_patterns("integrity"))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        runner = Runner(cfg, cache2, scheduler=cluster.scheduler_address, echo=lambda s: None)
        reports = runner.run("integrity")
        assert reports[-1].status == "ran"
        remote = runner.artifact("integrity")
    for name in ("hpl_m", "fault", "available", "n_gnss", "n_lte", "n_modes", "fault_kinds"):
        np.testing.assert_array_equal(getattr(remote, name), getattr(local, name))


def test_gps_sigma_model_values():
    # DO-229 / ADD model at 90° and 5°, with σ_URA = 1 m (terms computed by hand)
    tropo90 = 0.12 * 1.001 / np.sqrt(0.002001 + 1.0)
    mp90, noise90 = 0.13 + 0.53 * np.exp(-9.0), 0.15 + 0.43 * np.exp(-90 / 6.9)
    assert sigma_gps_m(90.0) == pytest.approx(np.sqrt(1 + tropo90**2 + mp90**2 + noise90**2))
    assert sigma_gps_m(5.0) > sigma_gps_m(30.0) > sigma_gps_m(90.0) > 1.0
