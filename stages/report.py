"""The offline route report: the seed's Table 2, its Fig. 3, a map, and a self-contained HTML.

Every function takes plain data (route dicts as in ``route.json``, per-node profiles, polygons
in ENU metres) and writes one file. The HTML embeds plotly.js and the PNGs, so it renders with
no network: no CDN, no tile server.
"""

from __future__ import annotations

import base64
import csv
import html
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

TABLE_COLUMNS = ("path", "travel distance (m)", "average HPL (m)", "maximum HPL (m)",
                 "ratio of nodes with faulty signals", "cost (m²)", "feasible")


def json_safe(obj):
    """A JSON-able copy: non-finite floats as None (JSON has no NaN or Infinity), numpy
    scalars as Python numbers.

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples and scalars.

    Returns
    -------
    object
    """
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def table_rows(paths: list[dict]) -> list[dict]:
    """Seed Table 2 rows.

    Parameters
    ----------
    paths : list of dict
        ``name`` plus :meth:`Route.summary` fields, as in route.json.

    Returns
    -------
    list of dict
        One row per path, keyed by :data:`TABLE_COLUMNS`; a path with unavailable nodes
        shows its HPL statistics over the available ones and how many are unavailable.
    """
    def num(x, fmt, unavailable=False):
        if x is None or not np.isfinite(x):  # JSON carries ∞ as null
            return "∞" if unavailable or (x is not None and x > 0) else "—"
        return format(x, fmt)

    def hpl(p, key):
        """Over the available nodes, with the count of unavailable ones (which make a path
        infeasible: their HPL is +inf)."""
        lost = p.get("unavailable_nodes", 0)
        if not lost:
            return num(p[key], ".1f")
        available = num(p.get(key.replace("_hpl_m", "_hpl_available_m")), ".1f")
        return f"{available} ({lost} unavailable)"

    def cost(p):
        lost = p.get("unavailable_nodes", 0)
        return "∞ (unavailable nodes)" if lost else num(p["cost"], ".4g")

    return [dict(zip(TABLE_COLUMNS, (
        p["name"], num(p["distance_m"], ".0f"), hpl(p, "mean_hpl_m"), hpl(p, "max_hpl_m"),
        num(p["fault_ratio"], ".3f"), cost(p),
        "yes" if p["feasible"] else "no"), strict=True)) for p in paths]


def write_table(rows: list[dict], md_path: Path, csv_path: Path) -> str:
    """Write table.md and table.csv.

    Parameters
    ----------
    rows : list of dict
        :func:`table_rows`.
    md_path, csv_path : Path
        Files to write.

    Returns
    -------
    str
        The markdown.
    """
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=TABLE_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    md = markdown_table(rows) + "\n"
    md_path.write_text(md)
    return md


def markdown_table(rows: list[dict]) -> str:
    """Table 2 rows (:func:`table_rows`) as a markdown table."""
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |",
             "|" + "|".join("---" for _ in TABLE_COLUMNS) + "|"]
    lines += ["| " + " | ".join(str(r[c]) for c in TABLE_COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def paths_geojson(paths: list[dict], lonlat_of_path: dict, path: Path) -> None:
    """paths.geojson: one LineString (lon, lat) per path with its Table 2 figures.

    Parameters
    ----------
    paths : list of dict
        Route dicts with ``name``.
    lonlat_of_path : dict
        name → ndarray [n, 2] (lon, lat degrees) of the path's nodes.
    path : Path
        File to write.
    """
    feats = []
    for p in paths:
        coords = lonlat_of_path.get(p["name"])
        if coords is None or len(coords) < 2:
            continue
        props = json_safe({k: p[k] for k in ("name", "distance_m", "mean_hpl_m", "max_hpl_m",
                                             "fault_ratio", "cost", "feasible")})
        feats.append({"type": "Feature", "properties": props,
                      "geometry": {"type": "LineString",
                                   "coordinates": [[round(x, 7), round(y, 7)] for x, y in coords]}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}, indent=1,
                               allow_nan=False, default=str))


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_profiles(profiles: dict, hal_m: float, path: Path) -> None:
    """The seed's Fig. 3: HPL and fault flags along each path, against distance travelled.

    Parameters
    ----------
    profiles : dict
        name → (spacing_m [n], hpl_m [n], fault [n]) over the nodes after the start.
    hal_m : float
        The HAL line.
    path : Path
        PNG to write.
    """
    plt = _mpl()
    n = max(len(profiles), 1)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n), sharex=True, squeeze=False)
    for ax, (name, (dist, hpl, fault)) in zip(axes[:, 0], profiles.items(), strict=False):
        x = np.cumsum(dist)
        ax.semilogy(x, np.clip(hpl, 1e-1, 1e5), lw=1.2, label="HPL")
        ax.axhline(hal_m, color="r", ls="--", lw=1, label=f"HAL {hal_m:g} m")
        bad = fault > 0
        ax.plot(x[bad], np.full(bad.sum(), hal_m * 0.15), "|", color="k", ms=8,
                label="faulty signal predicted")
        ax.set_ylabel("HPL (m)")
        finite = hpl[np.isfinite(hpl)]
        lost = len(hpl) - len(finite)
        ax.set_title(f"{name}: fault ratio {fault.mean():.2f}, mean HPL "
                     f"{finite.mean() if len(finite) else float('nan'):.1f} m"
                     + (f" over available nodes ({lost} unavailable)" if lost else ""),
                     fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("distance travelled (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def footprint_rings(footprints: list, extent: tuple | None = None,
                    tolerance_m: float = 0.5) -> list[np.ndarray]:
    """Exterior rings [n, 2] of the footprints for drawing: clipped to ``extent`` (x0, x1, y0,
    y1; None: whole), simplified to ``tolerance_m`` and rounded to 0.1 m (a map pixel is
    metres wide), empty parts dropped."""
    import shapely

    geoms = np.asarray(footprints, dtype=object)
    if not len(geoms):
        return []
    if extent is not None:
        geoms = shapely.clip_by_rect(geoms, extent[0], extent[2], extent[1], extent[3])
    parts = shapely.get_parts(shapely.simplify(geoms, tolerance_m))  # multi-parts apart
    parts = parts[(shapely.get_type_id(parts) == 3) & ~shapely.is_empty(parts)]  # polygons
    xy, ring = shapely.get_coordinates(shapely.get_exterior_ring(parts), return_index=True)
    return np.split(np.round(xy, 1), np.flatnonzero(np.diff(ring)) + 1) if len(xy) else []


def _draw_city(ax, footprints: list, extent: tuple | None, bs_xy: np.ndarray,
               bs_ids: list | None = None) -> None:
    """Footprints clipped to ``extent`` (x0, x1, y0, y1; None: no clipping); base stations
    inside as triangles, outside as labelled arrows at the edge pointing to them."""
    from matplotlib.collections import PolyCollection

    ax.add_collection(PolyCollection(footprint_rings(footprints, extent), facecolors="#cccccc",
                                     edgecolors="none"))  # one artist for every building
    ids = bs_ids or [f"BS {i + 1}" for i in range(len(bs_xy))]
    for (x, y), name in zip(bs_xy, ids, strict=True):
        if extent is None or (extent[0] <= x <= extent[1] and extent[2] <= y <= extent[3]):
            ax.plot(x, y, "b^", ms=8)
            ax.annotate(name, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
            continue
        cx, cy = (extent[0] + extent[1]) / 2, (extent[2] + extent[3]) / 2
        scale = min((extent[1] - cx) / abs(x - cx) if x != cx else np.inf,
                    (extent[3] - cy) / abs(y - cy) if y != cy else np.inf)
        ex, ey = cx + (x - cx) * scale * 0.95, cy + (y - cy) * scale * 0.95
        ax.annotate(f"{name} ({np.hypot(x - cx, y - cy) / 1e3:.1f} km)", (ex, ey),
                    xytext=(ex - (x - cx) * scale * 0.12, ey - (y - cy) * scale * 0.12),
                    fontsize=7, color="b", arrowprops={"arrowstyle": "->", "color": "b"})
    if extent:
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")


def plot_map(footprints: list, paths_xy: dict, hpl_of_path: dict, bs_xy: np.ndarray,
             hal_m: float, path: Path, extent: tuple | None = None,
             bs_ids: list | None = None) -> tuple:
    """Map PNG: footprints, each path's nodes coloured by HPL, base stations; returns the
    drawn (x0, x1, y0, y1).

    Parameters
    ----------
    footprints : list of shapely.Polygon
        ENU m; clipped to ``extent``.
    paths_xy : dict
        name → ndarray [n + 1, 2] of the nodes (start first), ENU m.
    hpl_of_path : dict
        name → HPL [n] of the nodes after the start, m.
    bs_xy : ndarray [B, 2]
        Base stations, ENU m; those outside ``extent`` are arrows at its edge.
    hal_m : float
        Colour scale reaches 2 × HAL.
    path : Path
        PNG to write.
    extent : tuple, optional
        (x0, x1, y0, y1) of the map, ENU m: the road area (default: whatever is drawn).
    bs_ids : list of str, optional
        Base-station labels.
    """
    plt = _mpl()
    fig, ax = plt.subplots(figsize=(7, 8))
    _draw_city(ax, footprints, extent, bs_xy, bs_ids)
    sc = None
    for k, (name, xy) in enumerate(paths_xy.items()):
        ax.plot(xy[:, 0], xy[:, 1], lw=0.8, color="k", alpha=0.4)
        h = hpl_of_path[name]
        sc = ax.scatter(xy[1:, 0], xy[1:, 1], c=np.clip(h, 0, 2 * hal_m), s=6, cmap="RdYlGn_r",
                        vmin=0, vmax=2 * hal_m)
        ax.annotate(name, xy[(k + 1) * len(xy) // (len(paths_xy) + 1)], fontsize=7)
    if sc is not None:
        fig.colorbar(sc, ax=ax, shrink=0.6, label=f"HPL (m, clipped at {2 * hal_m:g})")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    drawn = (*ax.get_xlim(), *ax.get_ylim())
    plt.close(fig)
    return drawn


def integrity_statistics(hpl_m: np.ndarray, fault: np.ndarray, available: np.ndarray,
                         fault_shares: dict | None = None) -> dict:
    """Per road node over the window: the city-wide integrity map.

    Parameters
    ----------
    hpl_m, fault, available : ndarray [N, T]
        The integrity artifact.
    fault_shares : dict, optional
        Kind letter → share [N] of the node's faulty epochs whose detection rests on it
        (:func:`stages.mhss.fault_kind_shares` along the epochs).

    Returns
    -------
    dict of ndarray [N]
        ``hpl_median_m`` and ``hpl_max_m`` over the node's available epochs (NaN: none),
        ``faulty_fraction`` and ``unavailable_fraction`` of all its epochs, and per kind
        ``faulty_nlos_<system>_share`` / ``faulty_lte_share``.
    """
    h = np.where(available, hpl_m, np.nan)
    none = ~available.any(axis=1)
    h[none] = 0.0  # placeholder so that the reductions stay quiet; reset below
    med, worst = np.nanmedian(h, axis=1), np.nanmax(h, axis=1)
    med[none] = worst[none] = np.nan
    shares = {("faulty_lte_share" if k == "L" else f"faulty_nlos_{k}_share"): v
              for k, v in (fault_shares or {}).items()}
    return {"hpl_median_m": med, "hpl_max_m": worst,
            "faulty_fraction": fault.mean(axis=1), "unavailable_fraction": 1 - available.mean(1),
            **shares}


def integrity_map_geojson(lonlat_deg: np.ndarray, stats: dict, path: Path) -> None:
    """integrity_map.geojson: one point per road node with :func:`integrity_statistics`."""
    feats = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [
        round(float(lon), 7), round(float(lat), 7)]}, "properties": json_safe(
        {"node_id": i, **{k: round(float(v[i]), 4) for k, v in stats.items()}})}
        for i, (lon, lat) in enumerate(lonlat_deg)]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats},
                               allow_nan=False))


def plot_integrity_map(footprints: list, xy_m: np.ndarray, stats: dict, hal_m: float,
                       extent: tuple, path: Path) -> None:
    """The city-wide map PNG: median HPL per road node, and where a fault is predicted."""
    plt = _mpl()
    fig, axes = plt.subplots(1, 2, figsize=(13, 7))
    for ax, key, label, vmax, cmap in (
            (axes[0], "hpl_median_m", "median HPL (m)", 2 * hal_m, "RdYlGn_r"),
            (axes[1], "faulty_fraction", "fraction of epochs faulty", 1.0, "magma_r")):
        _draw_city(ax, footprints, extent, np.zeros((0, 2)))
        sc = ax.scatter(xy_m[:, 0], xy_m[:, 1], c=np.clip(np.nan_to_num(stats[key], nan=vmax),
                                                          0, vmax), s=4, cmap=cmap, vmin=0,
                        vmax=vmax)
        fig.colorbar(sc, ax=ax, shrink=0.6, label=label)
        ax.set_title(f"{label} over the window", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_sweep(rows: list[dict], hal_m: float, path: Path) -> None:
    """Departure sweep PNG: the optimum's cost and max HPL against departure, infeasible
    departures marked."""
    plt = _mpl()
    t = np.array([r["offset_s"] for r in rows]) / 60.0
    ok = np.array([bool(r["feasible"]) for r in rows])
    cost = np.array([np.nan if r["cost"] is None else r["cost"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t[ok], cost[ok], "g.-", label="optimum cost (feasible)")
    ax.plot(t[~ok], np.zeros((~ok).sum()), "r|", ms=12, label="no feasible path")
    ax.set_xlabel("departure (min after trip.departure_utc)")
    ax.set_ylabel("Σ dist·HPL (m²)")
    ax.legend(fontsize=8)
    ax.set_title(f"{ok.sum()} of {len(rows)} departures feasible", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_frontier(pareto: list[dict], fault_max: float, hal_m: float, path: Path,
                  proven: bool = True) -> None:
    """Pareto set PNG: fault ratio against max HPL of the non-dominated paths, coloured by
    cost, with the constraints; the feasible region is the lower-left quadrant."""
    plt = _mpl()
    fig, ax = plt.subplots(figsize=(6, 4))
    if pareto:
        f = [p["fault_ratio"] for p in pareto]
        h = [p["max_hpl_m"] for p in pareto]
        sc = ax.scatter(f, h, c=[p["cost"] for p in pareto], cmap="viridis", s=25)
        fig.colorbar(sc, ax=ax, label="Σ dist·HPL (m²)")
    ax.axvline(fault_max, color="r", ls="--", lw=1, label=f"fault ratio {fault_max:g}")
    ax.axhline(hal_m, color="r", ls=":", lw=1, label=f"HAL {hal_m:g} m")
    ax.set_yscale("log")
    ax.set_xlabel("fault ratio")
    ax.set_ylabel("maximum HPL (m)")
    ax.set_title(f"{len(pareto)} non-dominated paths (cost, fault ratio, max HPL)"
                 + ("" if proven else ", within the search bounds"), fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def what_would_help(route: dict, sweep: dict) -> list[str]:
    """When no path is feasible: what would make one (a departure, a relaxed constraint).

    Parameters
    ----------
    route : dict
        route.json (``optimal``, ``constraints``, ``frontier``).
    sweep : dict
        sweep.json (``rows``, ``best``).

    Returns
    -------
    list of str
        Sentences for the report's first lines (empty when the request is feasible).
    """
    if route["optimal"]["feasible"]:
        return []
    c, f = route["constraints"], route["frontier"]

    def bound(key):
        return "" if f["proven_each"][key] else " (the smallest found within the search " \
                                                 "bound; a smaller one is not ruled out)"
    lines = []
    if f["min_fault_max"] is not None:
        lines.append(f"relaxing the fault ratio to {f['min_fault_max']:.3f} (HAL "
                     f"{c['hal_m']:g} m kept) gives a path{bound('min_fault_max')}")
    elif f["min_max_hpl_any"] is not None:
        lines.append(f"no path meets the HAL of {c['hal_m']:g} m at any fault ratio; the "
                     f"smallest maximum HPL of any path is {f['min_max_hpl_any']:.1f} m"
                     f"{bound('min_max_hpl_any')}")
    if f["min_hal_m"] is not None:
        lines.append(f"raising the HAL to {f['min_hal_m']:.1f} m (fault ratio "
                     f"{c['fault_max']:g} kept) gives a path{bound('min_hal_m')}")
    elif f["min_fault_ratio_any"] is not None:
        lines.append(f"no path meets the fault ratio {c['fault_max']:g} at any HAL; the "
                     f"smallest fault ratio of any path is {f['min_fault_ratio_any']:.3f}"
                     f"{bound('min_fault_ratio_any')}")
    rows = sweep["rows"]
    if len(rows) > 1:
        best = sweep["best"]
        lines.append(f"leaving at {best['departure_utc']} gives the least-cost feasible path "
                     f"({best['distance_m']:.0f} m, max HPL {best['max_hpl_m']:.1f} m, fault "
                     f"ratio {best['fault_ratio']:.3f}); {sum(r['feasible'] for r in rows)} of "
                     f"{len(rows)} departures are feasible" if best else
                     f"none of the {len(rows)} departures from {rows[0]['departure_utc']} to "
                     f"{rows[-1]['departure_utc']} has a feasible path")
    return lines


def html_report(title: str, summary_lines: list[str], table_md_rows: list[dict],
                footprints: list, paths_xy: dict, profile_of_path: dict, bs_xy: np.ndarray,
                bs_ids: list, hal_m: float, images: dict, path: Path,
                extent: tuple | None = None, epoch_map: dict | None = None) -> None:
    """A self-contained report.html: interactive map (plotly.js inlined), table, figures.

    Parameters
    ----------
    title : str
        Page title.
    summary_lines : list of str
        The lines above the table.
    table_md_rows : list of dict
        :func:`table_rows`.
    footprints, paths_xy, bs_xy :
        As :func:`plot_map`.
    profile_of_path : dict
        As :func:`plot_profiles`.
    bs_ids : list of str
        Base-station ids for the hover text.
    hal_m : float
        The HAL.
    images : dict
        caption → PNG path, embedded as data URIs.
    path : Path
        File to write.
    extent : tuple, optional
        (x0, x1, y0, y1) of the map's initial view, ENU m (the road area).
    epoch_map : dict, optional
        ``xy`` [N, 2] (ENU m), ``labels`` [F] and ``hpl_m`` [F, N]: the city-wide HPL at F
        epochs, drawn as a map with an epoch slider.
    """
    import plotly.graph_objects as go

    fig = go.Figure()
    if extent is None and footprints:
        import shapely

        x0, y0, x1, y1 = shapely.total_bounds(np.asarray(footprints, dtype=object))
        extent = (x0, x1, y0, y1)
    if extent is not None:  # the buildings as one raster under the traces (kB, not MB)
        fig.add_layout_image(source=_footprints_png(footprints, extent), xref="x", yref="y",
                             x=extent[0], y=extent[3], sizex=extent[1] - extent[0],
                             sizey=extent[3] - extent[2], sizing="stretch", layer="below")
    for name, xy in paths_xy.items():
        dist, hpl, fault = profile_of_path[name]
        along = np.cumsum(dist)
        fig.add_trace(go.Scatter(
            x=xy[1:, 0], y=xy[1:, 1], mode="lines+markers", name=name,
            line={"width": 1, "color": "rgba(0,0,0,0.3)"},
            marker={"size": 6, "color": np.clip(hpl, 0, 2 * hal_m), "colorscale": "RdYlGn",
                    "reversescale": True, "cmin": 0, "cmax": 2 * hal_m,
                    "colorbar": {"title": "HPL (m)"}, "showscale": name == next(iter(paths_xy))},
            text=[f"{name}<br>{a:.0f} m along<br>HPL {h:.1f} m<br>"
                  f"{'faulty signal' if f else 'no fault'}" for a, h, f in zip(along, hpl, fault,
                                                                                 strict=True)],
            hoverinfo="text"))
    if len(bs_xy):
        fig.add_trace(go.Scatter(x=bs_xy[:, 0], y=bs_xy[:, 1], mode="markers+text",
                                 marker={"symbol": "triangle-up", "size": 12, "color": "blue"},
                                 text=bs_ids, textposition="top center", name="LTE base stations"))
    fig.update_layout(height=750, margin={"l": 40, "r": 20, "t": 30, "b": 40},
                      xaxis={"title": "east (m)", "scaleanchor": "y",
                             **({"range": list(extent[:2])} if extent else {})},
                      yaxis={"title": "north (m)",
                             **({"range": list(extent[2:])} if extent else {})},
                      legend={"font": {"size": 10}, "orientation": "h", "y": -0.12})
    figures = {"route-map": fig.to_json()}
    plot_div = '<div id="route-map"></div>'
    if epoch_map is not None:
        figures["epoch-map"] = _epoch_map_figure(epoch_map, hal_m, extent).to_json()
        plot_div += '<h2>City-wide HPL by epoch</h2><div id="epoch-map"></div>'
    plot_div += _plotly_scripts(figures)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in TABLE_COLUMNS)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(r[c]))}</td>" for c in TABLE_COLUMNS)
                   + "</tr>" for r in table_md_rows)
    figs = "".join(
        f"<figure><img alt='{html.escape(cap)}' src='data:image/png;base64,"
        f"{_palette_png_base64(Path(p))}'><figcaption>{html.escape(cap)}"
        "</figcaption></figure>" for cap, p in images.items())
    lines = "".join(f"<li>{html.escape(s)}</li>" for s in summary_lines)
    path.write_text(f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:1.5em;max-width:1200px}}
table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:4px 8px;text-align:right}}
th{{background:#eee}}td:first-child{{text-align:left}}img{{max-width:100%}}
figure{{margin:1em 0}}</style></head>
<body><h1>{html.escape(title)}</h1><ul>{lines}</ul>
<h2>Paths (the seed's Table 2)</h2><table id="route-table"><thead><tr>{head}</tr></thead>
<tbody>{body}</tbody></table>
<h2>Map</h2>{plot_div}
<h2>Figures</h2>{figs}
</body></html>
""")


def _epoch_map_figure(epoch_map: dict, hal_m: float, extent: tuple | None):
    """A plotly map of every road node's HPL with one slider step per epoch."""
    import plotly.graph_objects as go

    xy, labels = epoch_map["xy"], epoch_map["labels"]
    # whole metres as uint8 (the colour scale ends at 2 × HAL): 1 byte per node and epoch
    hpl = np.clip(np.nan_to_num(np.asarray(epoch_map["hpl_m"], float), posinf=2 * hal_m),
                  0, min(2 * hal_m, 255)).round().astype(np.uint8)
    marker = {"size": 4, "colorscale": "RdYlGn", "reversescale": True, "cmin": 0,
              "cmax": 2 * hal_m, "colorbar": {"title": "HPL (m)"}}
    first = go.Scattergl(x=xy[:, 0].astype(np.float32), y=xy[:, 1].astype(np.float32),
                         mode="markers",
                         marker={**marker, "color": hpl[0]}, hoverinfo="skip")
    # a frame carries only the colours: the positions stay those of the first trace
    fig = go.Figure(data=[first], frames=[go.Frame(data=[{"marker": {**marker,
                                                                     "color": hpl[k]}}],
                                                   name=str(k)) for k in range(len(labels))])
    steps = [{"args": [[str(k)], {"frame": {"duration": 0, "redraw": True},
                                  "mode": "immediate"}], "label": lab, "method": "animate"}
             for k, lab in enumerate(labels)]
    fig.update_layout(height=650, sliders=[{"steps": steps, "currentvalue": {
        "prefix": "epoch "}}], margin={"l": 40, "r": 20, "t": 30, "b": 40},
        xaxis={"title": "east (m)", "scaleanchor": "y",
               **({"range": list(extent[:2])} if extent else {})},
        yaxis={"title": "north (m)", **({"range": list(extent[2:])} if extent else {})})
    return fig


def _footprints_png(footprints: list, extent: tuple, width_px: int = 1600) -> str:
    """The footprints inside ``extent`` as a transparent PNG data URI spanning it exactly."""
    import io

    from matplotlib.collections import PolyCollection

    plt = _mpl()
    w, h = extent[1] - extent[0], extent[3] - extent[2]
    fig = plt.figure(figsize=(width_px / 100, max(width_px * h / max(w, 1e-9), 1) / 100),
                     dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.add_collection(PolyCollection(footprint_rings(footprints, extent),
                                     facecolors="#b4b4b4", edgecolors="none",
                                     antialiased=False))  # two colours: a tiny PNG
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.axis("off")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", transparent=True)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _palette_png_base64(path: Path) -> str:
    """A figure PNG re-encoded with a 256-colour palette for embedding (about a third of the
    bytes; the file on disk keeps its full colour)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.open(path).convert("RGB").quantize(256).save(buf, format="PNG", optimize=True)
    return base64.b64encode(buf.getvalue()).decode()


@lru_cache(maxsize=1)
def _plotly_gz_base64() -> str:
    """plotly.js from the plotly package, gzip-compressed and base64-encoded (4.8 → 2.0 MB)."""
    import gzip
    from importlib.resources import files

    js = files("plotly").joinpath("package_data", "plotly.min.js").read_bytes()
    return base64.b64encode(gzip.compress(js, 9)).decode()


def _plotly_scripts(figures: dict) -> str:
    """Self-contained plotting: plotly.js inflated in the browser (DecompressionStream) from
    the page itself, then every figure drawn into the div of its id."""
    figs = ",".join(f"{json.dumps(div)}:{fig}" for div, fig in figures.items())
    return f"""<script id="plotly-gz" type="application/octet-stream">{_plotly_gz_base64()}</script>
<script>
(async () => {{
  const b64 = document.getElementById("plotly-gz").textContent;
  const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
  const inflated = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
  const code = document.createElement("script");
  code.textContent = await new Response(inflated).text();
  document.head.appendChild(code);
  const figures = {{{figs}}};
  for (const [id, fig] of Object.entries(figures)) {{
    await Plotly.newPlot(id, fig.data, fig.layout, {{responsive: true}});
    if (fig.frames) await Plotly.addFrames(id, fig.frames);
  }}
}})();
</script>"""


def verdict(optimal: dict) -> str:
    """One sentence on the route request.

    Parameters
    ----------
    optimal : dict
        route.json's ``optimal`` record (with ``diagnosis`` when infeasible).

    Returns
    -------
    str
    """
    if optimal["feasible"]:
        return (f"optimal path: {optimal['distance_m']:.0f} m, cost {optimal['cost']:.4g} m², "
                f"fault ratio {optimal['fault_ratio']:.3f}, max HPL "
                f"{optimal['max_hpl_m']:.1f} m")
    diag = optimal["diagnosis"]
    return ("no path satisfies the constraints (searched up to route.max_detour × the shortest "
            "length); binding: " + " and ".join(diag["binding"])
            + (" (jointly)" if diag.get("jointly") else " (each alone)")
            + f"; the shortest path exceeds the HAL at {diag['shortest_path_nodes_over_hal']} "
              f"nodes")
