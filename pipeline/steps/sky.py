"""sky step: the ephemeris → GNSS positions and az/el over the departure window (zarr), for
the constellations ``gnss.constellations`` names."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.config import Config, duration_s
from pipeline.steps.base import Context, Step, step_sources
from stages import sky as sky_mod


def ephemeris_source(cfg: Config) -> Path:
    """The ephemeris file ``gnss.ephemeris`` names."""
    return cfg.input_file("gnss.ephemeris")


def inputs(cfg: Config) -> dict[str, Path]:
    """The sky's input files: the ephemeris, and the TLE catalogue-number map where set."""
    out = {"gnss.ephemeris": ephemeris_source(cfg)}
    if cfg.gnss.tle_satno_map:
        out["gnss.tle_satno_map"] = cfg.input_file("gnss.tle_satno_map")
    return out


def load_ephemeris(cfg: Config) -> sky_mod.Ephemeris:
    """The ephemeris of the scenario, of its receiver's constellations."""
    files = inputs(cfg)
    return sky_mod.load_ephemeris(files["gnss.ephemeris"], cfg.gnss.constellations,
                                  files.get("gnss.tle_satno_map"))


def window_s(cfg: Config) -> float:
    """The sky (and integrity) window: every swept departure plus ``trip.window_s`` after it."""
    return duration_s(cfg.route.departure_window) + cfg.trip.window_s


def build(ctx: Context) -> dict:
    """Propagate the ephemeris over :func:`window_s`; writes sky.zarr and sky.png."""
    import zarr

    g, t = ctx.cfg.gnss, ctx.cfg.trip
    eph = load_ephemeris(ctx.cfg)
    sky = sky_mod.sky_window(eph, ctx.upstream("city").frame, t.departure_utc,
                             window_s(ctx.cfg), g.epoch_step_s, g.el_mask_deg)
    root = zarr.open_group(ctx.out_dir / "sky.zarr", mode="w")
    root.attrs.update({"ids": sky.ids, "source": eph.source, "skipped": eph.skipped,
                       "skipped_systems": eph.skipped_systems,
                       "constellations": list(g.constellations),
                       "el_mask_deg": g.el_mask_deg, "departure_utc": t.departure_utc})
    root.create_array("times_utc_ns", data=sky.times_utc.astype(np.int64))
    for name in ("xyz_m", "az_deg", "el_deg", "usable"):
        root.create_array(name, data=getattr(sky, name))
    sky_mod.plot_sky(sky, ctx.out_dir / "sky.png",
                     f"GNSS sky over the area centre, {str(sky.times_utc[0])[:19]} UTC "
                     f"+{window_s(ctx.cfg):.0f} s")
    n_use = sky.usable.sum(axis=1)
    systems = sky.systems
    per_system = {s: {"satellites": int((systems == s).sum()),
                      "usable_min": int(sky.usable[:, systems == s].sum(1).min()),
                      "usable_max": int(sky.usable[:, systems == s].sum(1).max())}
                  for s in dict.fromkeys(sorted(systems, key=sky_mod.SYSTEMS.index))}
    return {"epochs": len(sky.times_utc), "satellites": len(sky.ids),
            "usable_min": int(n_use.min()), "usable_max": int(n_use.max()),
            "per_system": per_system,
            "skipped": {k: v for k, v in eph.skipped.items() if k != "other_systems"},
            "skipped_by_system": eph.systems_summary(),
            "dropped": eph.drop_summary(), "without_orbit": sky.without_orbit}


def describe(s: dict) -> str:
    """The summary line, with the records dropped and the satellites without an orbit."""
    systems = sorted(s.get("per_system", {}).items(), key=lambda kv: sky_mod.SYSTEMS.index(kv[0]))
    per = ", ".join(f"{k} {v['satellites']} ({v['usable_min']}–{v['usable_max']} up)"
                    for k, v in systems)
    line = (f"{s['satellites']} satellites × {s['epochs']} epochs, "
            f"{s['usable_min']}–{s['usable_max']} above the mask ({per})")
    if s.get("skipped_by_system"):
        line += f"; records {s['skipped_by_system']}"
    if s.get("dropped"):
        line += f"; records dropped: {s['dropped']}"
    if s.get("without_orbit"):
        gaps = s["without_orbit"]
        line += (f"; warning: no valid orbit over part of the window for {len(gaps)} "
                 f"satellites ({', '.join(gaps[:8])}{', …' if len(gaps) > 8 else ''})")
    return line


def load_sky(d: Path) -> sky_mod.Sky:
    """The sky artifact of folder ``d``."""
    import zarr

    root = zarr.open_group(d / "sky.zarr", mode="r")
    return sky_mod.Sky(root["times_utc_ns"][:].astype("datetime64[ns]"), root.attrs["ids"],
                       *(root[n][:] for n in ("xyz_m", "az_deg", "el_deg", "usable")))


STEP = Step("sky", ("city",), ("gnss.constellations", "gnss.epoch_step_s", "gnss.el_mask_deg",
                               "trip.departure_utc",
                               "trip.window_s", "route.departure_window"),
            step_sources(__name__, "sky", "frames"), build, load_sky,
            inputs=inputs,
            files=("sky.zarr/zarr.json", "sky.png"),
            early=True, describe=describe)
