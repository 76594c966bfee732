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
        One row per path, keyed by :data:`TABLE_COLUMNS`; ∞ for an unavailable node's HPL.
    """
    def num(x, fmt, unavailable=False):
        if x is None or not np.isfinite(x):  # JSON carries ∞ as null
            return "∞" if unavailable or (x is not None and x > 0) else "—"
        return format(x, fmt)

    def hpl(p, key, fmt=".1f"):
        return num(p[key], fmt, p.get("unavailable_nodes", 0) > 0)

    return [dict(zip(TABLE_COLUMNS, (
        p["name"], num(p["distance_m"], ".0f"), hpl(p, "mean_hpl_m"), hpl(p, "max_hpl_m"),
        num(p["fault_ratio"], ".3f"), hpl(p, "cost", ".4g"),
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
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |",
             "|" + "|".join("---" for _ in TABLE_COLUMNS) + "|"]
    lines += ["| " + " | ".join(str(r[c]) for c in TABLE_COLUMNS) + " |" for r in rows]
    md = "\n".join(lines) + "\n"
    md_path.write_text(md)
    return md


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
        ax.set_title(f"{name}: fault ratio {fault.mean():.2f}, mean HPL {hpl.mean():.1f} m",
                     fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("distance travelled (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_map(footprints: list, paths_xy: dict, hpl_of_path: dict, bs_xy: np.ndarray,
             hal_m: float, path: Path) -> None:
    """Map PNG: footprints, each path's nodes coloured by HPL, base stations.

    Parameters
    ----------
    footprints : list of shapely.Polygon
        ENU m.
    paths_xy : dict
        name → ndarray [n + 1, 2] of the nodes (start first), ENU m.
    hpl_of_path : dict
        name → HPL [n] of the nodes after the start, m.
    bs_xy : ndarray [B, 2]
        Base stations, ENU m.
    hal_m : float
        Colour scale reaches 2 × HAL.
    path : Path
        PNG to write.
    """
    plt = _mpl()
    fig, ax = plt.subplots(figsize=(7, 8))
    for poly in footprints:
        ax.fill(*poly.exterior.xy, color="#cccccc", lw=0)
    sc = None
    for name, xy in paths_xy.items():
        ax.plot(xy[:, 0], xy[:, 1], lw=0.8, color="k", alpha=0.4)
        h = hpl_of_path[name]
        sc = ax.scatter(xy[1:, 0], xy[1:, 1], c=np.clip(h, 0, 2 * hal_m), s=6, cmap="RdYlGn_r",
                        vmin=0, vmax=2 * hal_m)
        ax.annotate(name, xy[len(xy) // 2], fontsize=7)
    if len(bs_xy):
        ax.plot(bs_xy[:, 0], bs_xy[:, 1], "b^", ms=8, label="LTE base station")
        ax.legend(fontsize=8, loc="lower left")
    if sc is not None:
        fig.colorbar(sc, ax=ax, shrink=0.6, label=f"HPL (m, clipped at {2 * hal_m:g})")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def html_report(title: str, summary_lines: list[str], table_md_rows: list[dict],
                footprints: list, paths_xy: dict, profile_of_path: dict, bs_xy: np.ndarray,
                bs_ids: list, hal_m: float, images: dict, path: Path) -> None:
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
    """
    import plotly.graph_objects as go

    fig = go.Figure()
    xs, ys = [], []
    for poly in footprints:
        x, y = poly.exterior.xy
        xs += [*x, None]
        ys += [*y, None]
    fig.add_trace(go.Scatter(x=xs, y=ys, fill="toself", mode="lines", line={"width": 0.5,
                             "color": "#999"}, fillcolor="rgba(150,150,150,0.5)",
                             name="buildings", hoverinfo="skip"))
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
                      xaxis={"title": "east (m)", "scaleanchor": "y"},
                      yaxis={"title": "north (m)"},
                      legend={"font": {"size": 10}, "orientation": "h", "y": -0.12})
    plot_div = fig.to_html(full_html=False, include_plotlyjs=True, div_id="route-map")
    head = "".join(f"<th>{html.escape(c)}</th>" for c in TABLE_COLUMNS)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(r[c]))}</td>" for c in TABLE_COLUMNS)
                   + "</tr>" for r in table_md_rows)
    figs = "".join(
        f"<figure><img alt='{html.escape(cap)}' src='data:image/png;base64,"
        f"{base64.b64encode(Path(p).read_bytes()).decode()}'><figcaption>{html.escape(cap)}"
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
    return ("no path satisfies the constraints; binding: " + " and ".join(diag["binding"])
            + (" (jointly)" if diag.get("jointly") else " (each alone)")
            + f"; the shortest path exceeds the HAL at {diag['shortest_path_nodes_over_hal']} "
              f"nodes")
