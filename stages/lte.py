"""LTE ranging: base stations, the multipath channel by ray tracing, and the tracking bias.

Channel (DESIGN.md §3 "lte"): the direct path, the ground reflection and specular reflections
off building walls up to second order. Candidate walls come from ray shooting at both ends —
walls the base station illuminates (rays over its whole sphere) and walls each receiver sees (a
fan of rays around it) — and every transmitter-lit × receiver-seen wall sequence is solved
exactly by the image method, then each leg of the path is validated by an Open3D occlusion
test. The shooting only prunes; the geometry of every kept path is exact, so delays carry no
ray-tube error (why not pure shooting-and-bouncing: its capture spheres give delay errors of
the order of the sphere radius, metres at 1 km, the size of the biases to be predicted).

Path gain: free space ``λ / (4π L)`` (L the unfolded length) × Fresnel coefficients (concrete,
ITU-R P.2040; vertical polarisation: TE off vertical walls, TM off the ground) × ``e^{−j2πL/λ}``.

Tracking bias (the seed's eqs. for ρ_MP, χ1, χ2): the early-minus-late power discriminator over
``B`` CRS subcarriers, ``D(e) = |Σ_b Σ_l α_l e^{−j2π(b/B)(τ_l/T_s+e−ξ)}|² −
|Σ_b Σ_l α_l e^{−j2π(b/B)(τ_l/T_s+e+ξ)}|²`` with b = 0..B−1, which is ``D_0 + χ1 + χ2`` expanded
about the first path; the receiver tracks its stable root ``e*`` nearest 0, and the range bias
is ``−c·T_s·e*``.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from stages.frames import C_M_S
from stages.materials import fresnel_coefficients, relative_permittivity
from stages.scene import WALL, Scene

N_SUBCARRIERS = 200  # B (DESIGN.md §3)
T_S_S = 1.0 / (15e3 * 2048)  # LTE sample period, 32.55 ns
XI = 0.5  # early-late half spacing in T_s
EPS_LEG_M = 0.02  # trim path legs at their end points against self-hits
PROJECT_HEADER = ["id", "lat", "lon", "height_m", "tx_power_dbm", "frequency_hz"]
OPENCELLID_HEADER = ["radio", "mcc", "net", "area", "cell", "unit", "lon", "lat", "range",
                     "samples", "changeable", "created", "updated", "averageSignal"]


class BaseStationError(ValueError):
    """A base-station file that cannot be used; names the file and the rows."""


# --------------------------------------------------------------------------- base stations

@dataclass
class BaseStations:
    """Transmitters: ``ids`` [B], ``lat_deg``, ``lon_deg``, ``height_m`` (antenna above ground),
    ``tx_power_dbm``, ``frequency_hz`` float[B]; ``counts`` of what reading kept and skipped."""

    ids: list[str]
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    height_m: np.ndarray
    tx_power_dbm: np.ndarray
    frequency_hz: np.ndarray
    counts: dict = field(default_factory=dict)

    def subset(self, keep: np.ndarray) -> BaseStations:
        idx = np.flatnonzero(keep)
        return BaseStations([self.ids[i] for i in idx], *(getattr(self, a)[idx] for a in (
            "lat_deg", "lon_deg", "height_m", "tx_power_dbm", "frequency_hz")),
            counts=dict(self.counts))


def _valid_coordinate(lat: float, lon: float) -> bool:
    return (np.isfinite(lat) and np.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180
            and not (lat == 0 and lon == 0))


def read_base_stations(path: str | Path, default_height_m: float = 30.0,
                       tx_power_dbm: float = 46.0, frequency_hz: float = 2.1e9) -> BaseStations:
    """Read a project CSV (``id,lat,lon,height_m,tx_power_dbm,frequency_hz``; '#' comments) or
    an OpenCelliD CSV (LTE rows only, cells of one site merged by position, the defaults for
    what the format lacks). Rows with bad coordinates are skipped and counted with their line
    numbers in ``counts["bad_rows"]``."""
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    except OSError as exc:
        raise BaseStationError(f"{path}: cannot read base stations ({exc})") from None
    body = [(i + 1, ln) for i, ln in enumerate(lines) if not ln.startswith("#")]
    if not body:
        raise BaseStationError(f"{path}: empty base-station file")
    header = [h.strip() for h in body[0][1].split(",")]
    rows = list(csv.DictReader([ln for _, ln in body]))
    numbers = [n for n, _ in body[1:]]
    counts: dict = {"rows": len(rows), "bad_rows": []}
    sites: dict = {}
    if header[:len(PROJECT_HEADER)] == PROJECT_HEADER:
        for n, row in zip(numbers, rows, strict=True):
            try:
                lat, lon = float(row["lat"]), float(row["lon"])
                vals = (float(row["height_m"]), float(row["tx_power_dbm"]),
                        float(row["frequency_hz"]))
            except (TypeError, ValueError):
                lat = lon = float("nan")
            if not _valid_coordinate(lat, lon):
                counts["bad_rows"].append(n)
                continue
            sites[row["id"]] = (lat, lon, *vals)
    elif header[:len(OPENCELLID_HEADER)] == OPENCELLID_HEADER:
        counts["lte_rows"] = 0
        for n, row in zip(numbers, rows, strict=True):
            if row["radio"] != "LTE":
                continue
            counts["lte_rows"] += 1
            try:
                lat, lon = float(row["lat"]), float(row["lon"])
            except (TypeError, ValueError):
                lat = lon = float("nan")
            if not _valid_coordinate(lat, lon):
                counts["bad_rows"].append(n)
                continue
            site = (round(lat, 5), round(lon, 5))  # one site: cells at the same position
            sites.setdefault(site, (lat, lon, default_height_m, tx_power_dbm, frequency_hz,
                                    f"{row['mcc']}-{row['net']}-{row['area']}-{row['cell']}"))
        sites = {v[5]: v[:5] for v in sites.values()}
    else:
        raise BaseStationError(f"{path}: unknown header {','.join(header)!r}; expected "
                               f"{','.join(PROJECT_HEADER)!r} or the OpenCelliD header")
    counts["sites"] = len(sites)
    counts["bad_rows_count"] = len(counts["bad_rows"])
    counts["bad_rows"] = counts["bad_rows"][:20]
    ids = list(sites)
    arr = np.array([sites[i] for i in ids], dtype=float).reshape(-1, 5)
    return BaseStations(ids, *arr.T, counts=counts)


# --------------------------------------------------------------------------- geometry

@dataclass(frozen=True)
class WallQuads:
    """Vertical wall rectangles: base segment p → q, heights z0..z1, outward normal (n_x, n_y),
    plane offset (p·n). ``of_triangle`` maps scene triangles to quads (−1 for non-walls)."""

    p: np.ndarray
    q: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    n: np.ndarray
    offset: np.ndarray
    of_triangle: np.ndarray

    @classmethod
    def from_scene(cls, scene: Scene) -> WallQuads:
        walls = np.flatnonzero(scene.kind == WALL)
        v = scene.vertices_m[scene.triangles[walls]]  # [W, 3, 3]
        z0, z1 = v[:, :, 2].min(1), v[:, :, 2].max(1)
        n = scene.normal[walls, :2]
        along = np.stack([-n[:, 1], n[:, 0]], 1)  # direction p → q for outward n = (dy, −dx)
        s = np.einsum("wij,wj->wi", v[:, :, :2], along)
        p = v[np.arange(len(v)), s.argmin(1), :2]
        q = v[np.arange(len(v)), s.argmax(1), :2]
        key = np.round(np.column_stack([p, q, z0, z1]), 3)
        uniq, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        of_tri = np.full(scene.n_triangles, -1, dtype=np.int64)
        of_tri[walls] = inv.ravel()
        nq = n[first]
        return cls(p[first], q[first], z0[first], z1[first], nq,
                   (p[first] * nq).sum(1), of_tri)

    def __len__(self) -> int:
        return len(self.z0)

    def arrays(self):
        return (self.p, self.q, self.z0, self.z1, self.n, self.offset)


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors [n, 3] (golden-angle spiral)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5.0**0.5) * k
    r = np.sqrt(1.0 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _first_hit_quads(scene: Scene, quads: WallQuads, origins: np.ndarray,
                     directions: np.ndarray) -> np.ndarray:
    import open3d as o3d

    rays = np.empty((len(origins), 6), dtype=np.float32)
    rays[:, :3], rays[:, 3:] = origins, directions
    hit = scene.raycasting.cast_rays(o3d.core.Tensor.from_numpy(rays))
    t = hit["t_hit"].numpy()
    prim = np.where(np.isfinite(t), hit["primitive_ids"].numpy(), 0).astype(np.int64)
    return np.where(np.isfinite(t), quads.of_triangle[prim], -1)


def walls_seen_from_points(scene: Scene, quads: WallQuads, points_m: np.ndarray,
                           n_azimuths: int = 360,
                           elevations_deg=(0.0, 5.0, 12.0, 22.0, 35.0, 55.0)):
    """Walls each point sees: CSR (offsets [N+1], quad ids) from a fan of rays around it."""
    az = np.radians((np.arange(n_azimuths) + 0.5) * 360.0 / n_azimuths)
    el = np.radians(np.asarray(elevations_deg))
    e, a = np.meshgrid(el, az, indexing="ij")
    fan = np.column_stack([np.cos(e.ravel()) * np.sin(a.ravel()),
                           np.cos(e.ravel()) * np.cos(a.ravel()), np.sin(e.ravel())])
    m = len(fan)
    q = _first_hit_quads(scene, quads, np.repeat(points_m, m, 0), np.tile(fan, (len(points_m), 1)))
    q = q.reshape(len(points_m), m)
    ids = [np.unique(row[row >= 0]) for row in q]
    offsets = np.concatenate([[0], np.cumsum([len(i) for i in ids])])
    return offsets, (np.concatenate(ids) if ids else np.zeros(0, np.int64))


def walls_lit_from(scene: Scene, quads: WallQuads, tx_m: np.ndarray, n_rays: int) -> np.ndarray:
    """Walls a transmitter illuminates: first hits of ``n_rays`` rays over its sphere."""
    dirs = fibonacci_sphere(n_rays)
    q = _first_hit_quads(scene, quads, np.repeat(tx_m[None], n_rays, 0), dirs)
    return np.unique(q[q >= 0])


@numba.njit(cache=True)
def _in_quad(x, y, z, px, py, qx, qy, z0, z1):  # pragma: no cover (compiled)
    dx, dy = qx - px, qy - py
    s = ((x - px) * dx + (y - py) * dy) / (dx * dx + dy * dy)
    return 0.0 <= s <= 1.0 and z0 <= z <= z1


@numba.njit(cache=True)
def _single_bounce_kernel(tx, rx, offsets, seen, p, q, z0, z1, n, off):  # pragma: no cover
    """First-order image-method paths: (node, wall, Q[3]) for every wall a node sees."""
    cap = seen.size
    node, wall = np.empty(cap, np.int64), np.empty(cap, np.int64)
    pts = np.empty((cap, 3))
    m = 0
    for k in range(rx.shape[0]):
        for idx in range(offsets[k], offsets[k + 1]):
            w = seen[idx]
            d_tx = n[w, 0] * tx[0] + n[w, 1] * tx[1] - off[w]
            d_rx = n[w, 0] * rx[k, 0] + n[w, 1] * rx[k, 1] - off[w]
            if d_tx <= 0.0 or d_rx <= 0.0:
                continue
            s = d_rx / (d_rx + d_tx)  # along rx → image(tx)
            ix, iy = tx[0] - 2 * d_tx * n[w, 0], tx[1] - 2 * d_tx * n[w, 1]
            x = rx[k, 0] + s * (ix - rx[k, 0])
            y = rx[k, 1] + s * (iy - rx[k, 1])
            z = rx[k, 2] + s * (tx[2] - rx[k, 2])
            if _in_quad(x, y, z, p[w, 0], p[w, 1], q[w, 0], q[w, 1], z0[w], z1[w]):
                node[m], wall[m] = k, w
                pts[m, 0], pts[m, 1], pts[m, 2] = x, y, z
                m += 1
    return node[:m], wall[:m], pts[:m]


@numba.njit(cache=True)
def _double_bounce_kernel(tx, rx, offsets, seen, lit, p, q, z0, z1, n, off):  # pragma: no cover
    """Second-order paths tx → wall i (lit) → wall j (seen) → rx: (node, i, j, Q1, Q2)."""
    out_n, out_i, out_j = [], [], []
    out_q1, out_q2 = [], []
    for k in range(rx.shape[0]):
        for idx in range(offsets[k], offsets[k + 1]):
            j = seen[idx]
            d_rx = n[j, 0] * rx[k, 0] + n[j, 1] * rx[k, 1] - off[j]
            if d_rx <= 0.0:
                continue
            for i in lit:
                if i == j:
                    continue
                d_tx = n[i, 0] * tx[0] + n[i, 1] * tx[1] - off[i]
                if d_tx <= 0.0:
                    continue
                t1x, t1y = tx[0] - 2 * d_tx * n[i, 0], tx[1] - 2 * d_tx * n[i, 1]
                d_t1 = n[j, 0] * t1x + n[j, 1] * t1y - off[j]
                if d_t1 <= 0.0:
                    continue
                t2x, t2y = t1x - 2 * d_t1 * n[j, 0], t1y - 2 * d_t1 * n[j, 1]
                s = d_rx / (d_rx + d_t1)  # rx → image(image(tx)) crosses plane j
                x2 = rx[k, 0] + s * (t2x - rx[k, 0])
                y2 = rx[k, 1] + s * (t2y - rx[k, 1])
                z2 = rx[k, 2] + s * (tx[2] - rx[k, 2])
                if not _in_quad(x2, y2, z2, p[j, 0], p[j, 1], q[j, 0], q[j, 1], z0[j], z1[j]):
                    continue
                d_q2 = n[i, 0] * x2 + n[i, 1] * y2 - off[i]
                d_t1i = n[i, 0] * t1x + n[i, 1] * t1y - off[i]  # = −d_tx
                if d_q2 <= 0.0:
                    continue
                s2 = d_q2 / (d_q2 - d_t1i)  # Q2 → image(tx) crosses plane i
                x1 = x2 + s2 * (t1x - x2)
                y1 = y2 + s2 * (t1y - y2)
                z1p = z2 + s2 * (tx[2] - z2)
                if not _in_quad(x1, y1, z1p, p[i, 0], p[i, 1], q[i, 0], q[i, 1], z0[i], z1[i]):
                    continue
                out_n.append(k)
                out_i.append(i)
                out_j.append(j)
                out_q1.append((x1, y1, z1p))
                out_q2.append((x2, y2, z2))
    return out_n, out_i, out_j, out_q1, out_q2


def _legs_clear(scene: Scene, starts: list[np.ndarray], ends: list[np.ndarray]) -> np.ndarray:
    """True where every leg start → end [M, 3] of a path is unobstructed (one batched call)."""
    import open3d as o3d

    if not starts or len(starts[0]) == 0:
        return np.zeros(len(starts[0]) if starts else 0, dtype=bool)
    a, b = np.concatenate(starts), np.concatenate(ends)
    vec = b - a
    length = np.linalg.norm(vec, axis=1, keepdims=True)
    unit = vec / np.maximum(length, 1e-9)
    rays = np.empty((len(a), 6), dtype=np.float32)
    rays[:, :3] = a + EPS_LEG_M * unit
    rays[:, 3:] = unit * np.maximum(length - 2 * EPS_LEG_M, 0.0)
    hit = scene.raycasting.test_occlusions(o3d.core.Tensor.from_numpy(rays), tnear=0.0,
                                           tfar=1.0).numpy().astype(bool)
    return ~hit.reshape(len(starts), -1).any(axis=0)


@dataclass
class Paths:
    """Propagation paths of one receiver, first arrival first: ``delay_s``, complex ``gain``
    (amplitude, relative to an isotropic 1 W transmitter), ``n_bounces``, ``kind``
    (0 direct, 1 ground, 2 one wall, 3 two walls) and ``bounce_m`` [L, 2, 3], the reflection
    points in path order (NaN where the path has fewer)."""

    delay_s: np.ndarray
    gain: np.ndarray
    n_bounces: np.ndarray
    kind: np.ndarray
    bounce_m: np.ndarray


def free_space_gain(length_m, frequency_hz: float) -> np.ndarray:
    """Amplitude gain λ / (4π L) of free space (Friis)."""
    return (C_M_S / frequency_hz) / (4.0 * np.pi * np.asarray(length_m, dtype=float))


def propagation_paths(scene: Scene, tx_enu_m: np.ndarray, rx_enu_m: np.ndarray,
                      frequency_hz: float, max_reflections: int = 2,
                      threshold_db: float = -130.0, n_rays: int = 200_000,
                      quads: WallQuads | None = None, seen=None,
                      lit: np.ndarray | None = None) -> list[Paths]:
    """Direct, ground-reflected and wall-reflected paths (≤ ``max_reflections`` walls) from one
    transmitter to N receivers [N, 3]; paths with power gain below ``threshold_db`` dropped.

    ``quads``, ``seen`` (:func:`walls_seen_from_points` of ``rx_enu_m``) and ``lit``
    (:func:`walls_lit_from` of ``tx_enu_m``) may be passed in when the caller reuses them
    across transmitters or receiver batches.
    """
    tx = np.asarray(tx_enu_m, dtype=float)
    rx = np.asarray(rx_enu_m, dtype=float).reshape(-1, 3)
    quads = WallQuads.from_scene(scene) if quads is None else quads
    offsets, seen_ids = walls_seen_from_points(scene, quads, rx) if seen is None else seen
    eta = relative_permittivity(frequency_hz)
    p, q, z0, z1, n, off = quads.arrays()
    nodes, lengths, gammas, kinds, bounces = [], [], [], [], []

    def add(node, legs_start, legs_end, gamma, kind):
        ok = _legs_clear(scene, legs_start, legs_end)
        length = sum(np.linalg.norm(e - s, axis=1) for s, e in zip(legs_start, legs_end,
                                                                     strict=True))
        points = np.full((len(node), 2, 3), np.nan)
        for b, start in enumerate(legs_start[1:]):
            points[:, b] = start
        nodes.append(node[ok])
        lengths.append(length[ok])
        gammas.append(gamma[ok])
        kinds.append(np.full(ok.sum(), kind))
        bounces.append(points[ok])

    all_nodes = np.arange(len(rx))
    txs = np.repeat(tx[None], len(rx), 0)
    add(all_nodes, [txs], [rx], np.ones(len(rx), complex), 0)
    if max_reflections >= 1:
        # ground (TM for vertical polarisation): image of tx below z = 0
        s = rx[:, 2] / (rx[:, 2] + tx[2])
        g = rx + s[:, None] * (np.array([tx[0], tx[1], -tx[2]]) - rx)
        cos_g = (tx[2] + rx[:, 2]) / np.linalg.norm(rx - [tx[0], tx[1], -tx[2]], axis=1)
        add(all_nodes, [txs, g], [g, rx], fresnel_coefficients(cos_g, eta)[1], 1)
        k1, w1, q1 = _single_bounce_kernel(tx, rx, offsets, seen_ids, p, q, z0, z1, n, off)
        cos1 = _cos_incidence(q1 - tx, n[w1])
        add(k1, [np.repeat(tx[None], len(k1), 0), q1], [q1, rx[k1]],
            fresnel_coefficients(cos1, eta)[0], 2)
    if max_reflections >= 2:
        lit = walls_lit_from(scene, quads, tx, n_rays) if lit is None else lit
        k2, i2, j2, qa, qb = _double_bounce_kernel(tx, rx, offsets, seen_ids, lit, p, q, z0, z1,
                                                   n, off)
        k2, i2, j2 = (np.array(v, dtype=np.int64) for v in (k2, i2, j2))
        qa, qb = np.array(qa, dtype=float).reshape(-1, 3), np.array(qb, dtype=float).reshape(-1, 3)
        gam = (fresnel_coefficients(_cos_incidence(qa - tx, n[i2]), eta)[0]
               * fresnel_coefficients(_cos_incidence(qb - qa, n[j2]), eta)[0])
        add(k2, [np.repeat(tx[None], len(k2), 0), qa, qb], [qa, qb, rx[k2]], gam, 3)

    node, length, gamma, kind, pts = (np.concatenate(v) for v in (nodes, lengths, gammas,
                                                                    kinds, bounces))
    gain = free_space_gain(length, frequency_hz) * gamma * np.exp(
        -2j * np.pi * length * frequency_hz / C_M_S)
    keep = 20 * np.log10(np.maximum(np.abs(gain), 1e-300)) >= threshold_db
    order = np.flatnonzero(keep)[np.lexsort((length[keep], node[keep]))]
    node, length, gain, kind, pts = (a[order] for a in (node, length, gain, kind, pts))
    bounds = np.searchsorted(node, np.arange(len(rx) + 1))
    n_bounce = np.array([0, 1, 1, 2])
    return [Paths(length[a:b] / C_M_S, gain[a:b], n_bounce[kind[a:b]], kind[a:b], pts[a:b])
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def channel_table(paths_by_bs: list[list[Paths]], rx_enu_m: np.ndarray, tx_enu_m: np.ndarray,
                  tx_power_dbm: np.ndarray, max_paths: int) -> dict:
    """Per receiver × base station [K, B] arrays of the lte artifact from their paths.

    ``paths_by_bs[b][k]`` (None: not computed, e.g. out of range). Keeps the ``max_paths``
    strongest paths, in delay order: ``path_delay_s``, ``path_gain`` [K, B, P];
    ``n_paths``, ``received``, ``first_excess_m`` (c·τ0 − geometric range), ``bias_m``
    (first excess + :func:`discriminator_bias_m`, the pseudorange bias), ``power_dbm``
    (total received power).
    """
    k, b = len(rx_enu_m), len(tx_enu_m)
    delay = np.full((k, b, max_paths), np.nan)
    gain = np.zeros((k, b, max_paths), np.complex64)
    n_paths = np.zeros((k, b), np.int16)
    for j, paths in enumerate(paths_by_bs):
        for r, path in enumerate(paths):
            if path is None or len(path.delay_s) == 0:
                continue
            keep = np.sort(np.argsort(-np.abs(path.gain))[:max_paths])
            n_paths[r, j] = len(keep)
            delay[r, j, :len(keep)] = path.delay_s[keep]
            gain[r, j, :len(keep)] = path.gain[keep]
    received = n_paths > 0
    geometric = np.linalg.norm(rx_enu_m[:, None, :] - tx_enu_m[None, :, :], axis=2)
    first_excess = np.where(received, C_M_S * delay[:, :, 0] - geometric, np.nan)
    bias = np.full((k, b), np.nan)
    power = np.full((k, b), np.nan)
    if received.any():
        bias[received] = first_excess[received] + discriminator_bias_m(delay[received],
                                                                       gain[received])
        total = (np.abs(gain[received].astype(np.complex128)) ** 2).sum(-1)
        power[received] = 10 * np.log10(total) + np.broadcast_to(tx_power_dbm, (k, b))[received]
    return {"received": received, "first_excess_m": first_excess, "bias_m": bias,
            "power_dbm": power, "n_paths": n_paths, "path_delay_s": delay, "path_gain": gain}


def subset_rows(offsets: np.ndarray, ids: np.ndarray, rows: np.ndarray):
    """The CSR rows ``rows`` of (offsets, ids), e.g. of :func:`walls_seen_from_points`."""
    parts = [ids[offsets[r]:offsets[r + 1]] for r in rows]
    lengths = np.array([len(p) for p in parts], dtype=np.int64)
    return (np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
            np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64))


def _cos_incidence(incoming: np.ndarray, n_xy: np.ndarray) -> np.ndarray:
    d = incoming / np.linalg.norm(incoming, axis=1, keepdims=True)
    return np.abs(d[:, 0] * n_xy[:, 0] + d[:, 1] * n_xy[:, 1])


# --------------------------------------------------------------------------- discriminator

def _subcarrier_sum(x: np.ndarray, n_sub: int) -> np.ndarray:
    """Σ_{b=0}^{B−1} e^{−j2π b x / B} in closed form (geometric series; B where x/B ∈ ℤ)."""
    w = np.exp(-2j * np.pi * x / n_sub)
    num = 1.0 - w**n_sub
    den = 1.0 - w
    small = np.abs(den) < 1e-12
    return np.where(small, n_sub, num / np.where(small, 1.0, den))


def discriminator(e, tau_ts, alpha, n_sub: int = N_SUBCARRIERS, xi: float = XI) -> np.ndarray:
    """D(e) of paths with delays ``tau_ts`` (in T_s, relative to the first) and complex
    amplitudes ``alpha`` (relative to the first), both [..., L]; ``e`` [..., M] → D [..., M]."""
    e = np.asarray(e, dtype=float)[..., :, None]
    tau = np.asarray(tau_ts, dtype=float)[..., None, :]
    a = np.asarray(alpha, dtype=complex)[..., None, :]
    early = (a * _subcarrier_sum(tau + e - xi, n_sub)).sum(-1)
    late = (a * _subcarrier_sum(tau + e + xi, n_sub)).sum(-1)
    return np.abs(early) ** 2 - np.abs(late) ** 2


def tracking_error_ts(tau_ts, alpha, n_sub: int = N_SUBCARRIERS, xi: float = XI,
                      search: float = 1.5, step: float = 0.005) -> np.ndarray:
    """Stable root e* of D(e) = 0 nearest 0 (dD/de > 0), in T_s, for path sets [..., L].

    A scan over ±``search`` brackets the sign changes from − to +; 40 bisection steps refine
    the one nearest 0 (to < 1e-12 T_s). NaN where no stable root lies in the scan.
    """
    tau = np.asarray(tau_ts, dtype=float)
    alpha = np.asarray(alpha, dtype=complex)
    grid = np.arange(-search, search + step / 2, step)
    d = discriminator(np.broadcast_to(grid, (*tau.shape[:-1], len(grid))), tau, alpha, n_sub, xi)
    up = (d[..., :-1] < 0) & (d[..., 1:] >= 0)
    dist = np.where(up, np.abs(grid[:-1] + step / 2), np.inf)
    k = dist.argmin(-1)
    found = np.isfinite(np.take_along_axis(dist, k[..., None], -1)[..., 0])
    lo, hi = grid[k], grid[k] + step
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        dm = discriminator(mid[..., None], tau, alpha, n_sub, xi)[..., 0]
        lo, hi = np.where(dm < 0, mid, lo), np.where(dm < 0, hi, mid)
    return np.where(found, 0.5 * (lo + hi), np.nan)


def discriminator_bias_m(delay_s, gain, n_sub: int = N_SUBCARRIERS, xi: float = XI):
    """Range bias −c·T_s·e* (m) of the tracked peak relative to the first arrival.

    ``delay_s`` and complex ``gain`` [..., L], first arrival first; padded slots carry gain 0.
    Positive for a delayed in-phase echo. A single path gives 0.
    """
    delay = np.asarray(delay_s, dtype=float)
    g = np.asarray(gain, dtype=complex)
    tau = np.nan_to_num((delay - delay[..., :1]) / T_S_S)
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = np.where(np.abs(g[..., :1]) > 0, g / g[..., :1], 0)
    return -C_M_S * T_S_S * tracking_error_ts(tau, np.nan_to_num(alpha), n_sub, xi)


def multipath_error_envelope(tau_ts, alpha: complex) -> np.ndarray:
    """Range bias (m) of one echo of relative amplitude ``alpha`` at each delay ``tau_ts``
    (in T_s) behind a unit direct path: the discriminator's multipath error envelope."""
    tau = np.asarray(tau_ts, dtype=float)
    delays = np.stack([np.zeros_like(tau), tau * T_S_S], axis=-1)
    gains = np.stack([np.ones_like(tau, dtype=complex), np.full(tau.shape, alpha, complex)], -1)
    return discriminator_bias_m(delays, gains)


# --------------------------------------------------------------------------- noise

NOISE_DENSITY_DBM_HZ = -174.0  # thermal noise at 290 K
NOISE_FIGURE_DB = 5.0
DLL_BANDWIDTH_HZ = 0.05
INTEGRATION_S = 0.01  # one LTE frame
SIGMA_FLOOR_M = 1.0


def sigma_lte_m(cn0_dbhz, loop_bandwidth_hz: float = DLL_BANDWIDTH_HZ,
                integration_s: float = INTEGRATION_S, spacing_ts: float = 2 * XI,
                floor_m: float = SIGMA_FLOOR_M) -> np.ndarray:
    """Code-tracking σ (m) of the early-minus-late power DLL at carrier-to-noise density C/N0.

    Kaplan & Hegarty, *Understanding GPS* (2nd ed., 2006) eq. 5.65 with the LTE sample period
    T_s as the chip: σ² = (B_L d / (2 C/N0)) (1 + 2 / (T C/N0 (2 − d))) chips², d = 2ξ;
    combined with a floor (unmodelled residuals: base-station clock and position errors),
    σ = √(σ_DLL² + floor²).
    """
    cn0 = 10.0 ** (np.asarray(cn0_dbhz, dtype=float) / 10.0)
    d = spacing_ts
    var = loop_bandwidth_hz * d / (2 * cn0) * (1 + 2 / (integration_s * cn0 * (2 - d)))
    return np.sqrt(var * (C_M_S * T_S_S) ** 2 + floor_m**2)


def cn0_dbhz(rx_power_dbm, noise_figure_db: float = NOISE_FIGURE_DB):
    """C/N0 (dB-Hz) of a received power against thermal noise plus the receiver's noise figure."""
    return np.asarray(rx_power_dbm, dtype=float) - (NOISE_DENSITY_DBM_HZ + noise_figure_db)
