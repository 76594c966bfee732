"""GPS visibility and single-reflection atlas: node × sky cell, by Open3D ray casting.

For every road node and every cell of a regular azimuth/elevation grid above the mask:

``los``                 the direct ray toward the cell centre is unobstructed;
``nlos_excess_m``       extra path length of the best single specular wall reflection that
                        reaches the node from a satellite at the cell centre (NaN: none);
``reflection_loss_db``  its Fresnel power loss (concrete, ITU-R P.2040, GPS L1);
``co_loss_db``          its co-polar (RHCP stays RHCP) power loss, and
``cross_loss_db``       its cross-polar (RHCP → LHCP) power loss
                        (:func:`stages.materials.circular_losses_db`).

Far-field (plane-wave) geometry, DESIGN.md §3 "atlas". One batch of rays from the node toward
every cell centre gives the LOS mask and the walls around the node. A ray ``v`` that first hits
a wall of outward normal ``n`` is mirrored, ``u = v − 2(v·n)n``; ``u`` is snapped to its cell
centre ``u_c``, and the specular geometry is solved exactly for ``u_c`` on that wall's plane:
arrival direction ``v_c = u_c − 2(u_c·n)n``, specular point at ``t_c = d / (u_c·n)`` (``d`` the
node's distance to the plane), excess ``2 d (u_c·n)`` (= ``t(1 − v·u)``; for a vertical wall
``2 d cos el cos Δaz``). The candidate is valid if the ray node → ``v_c`` hits that same wall
at ``t_c`` (the specular point lies on the wall and the node sees it) and the ray from the
specular point toward ``u_c`` is unobstructed. Of several valid reflections the best is the one
with the smallest excess path: the earliest reflected arrival. Only walls reflect: roofs, the
ground and the terrain (:mod:`stages.terrain`) block rays but are not GPS reflectors.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numba
import numpy as np

from stages.frames import F_L1_HZ, unit_from_azel
from stages.materials import circular_losses_db, reflection_loss_db
from stages.scene import GROUND, STRUCTURE, WALL, Scene

_SURFACE_OFFSET_M = 0.01  # lift ray origins off a surface against self-hits (float32 Embree)
# L1 concrete reflection losses (total, co-, cross-polar) tabulated over cos(incidence);
# linear interpolation < 0.01 dB off the closed forms (the polar ones capped where they diverge)
_COS_TABLE = np.linspace(0.0, 1.0, 2001)
_L1_LOSS_TABLES_DB = np.minimum(np.stack([reflection_loss_db(_COS_TABLE, F_L1_HZ),
                                          *circular_losses_db(_COS_TABLE, F_L1_HZ)]), 99.0)


@dataclass(frozen=True)
class SkyGrid:
    """Regular az/el cells above the mask; cell centres ``az_deg`` [A] and ``el_deg`` [E]."""

    az_step_deg: float = 1.0
    el_step_deg: float = 1.0
    el_mask_deg: float = 5.0

    @property
    def az_deg(self) -> np.ndarray:
        """Cell-centre azimuths [A], degrees clockwise from north."""
        return (np.arange(int(round(360.0 / self.az_step_deg))) + 0.5) * self.az_step_deg

    @property
    def el_deg(self) -> np.ndarray:
        """Cell-centre elevations [E], degrees, from the mask up."""
        n = int(np.ceil((90.0 - self.el_mask_deg) / self.el_step_deg - 1e-9))
        return np.minimum(self.el_mask_deg + (np.arange(n) + 0.5) * self.el_step_deg, 90.0)

    @property
    def shape(self) -> tuple[int, int]:
        """(E, A): elevation rows × azimuth columns."""
        return len(self.el_deg), len(self.az_deg)

    def directions(self) -> np.ndarray:
        """Unit ENU vectors of the cell centres [E·A, 3], elevation-major."""
        el, az = np.meshgrid(self.el_deg, self.az_deg, indexing="ij")
        return unit_from_azel(az.ravel(), el.ravel())

    def cell_of(self, az_deg, el_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(i_el, i_az, inside) of the nearest cell; ``inside`` False below the mask."""
        az = np.asarray(az_deg, dtype=float) % 360.0
        el = np.asarray(el_deg, dtype=float)
        n_el, n_az = self.shape
        inside = np.isfinite(el) & np.isfinite(az) & (el >= self.el_mask_deg) & (el <= 90.0)
        az, el = np.where(inside, az, 0.0), np.where(inside, el, self.el_mask_deg)
        i_az = np.floor(az / self.az_step_deg).astype(np.int64) % n_az
        i_el = np.floor((el - self.el_mask_deg) / self.el_step_deg).astype(np.int64)
        return np.clip(i_el, 0, n_el - 1), i_az, inside


@dataclass
class Atlas:
    """Per node and sky cell: ``los`` bool[N, E, A], ``nlos_excess_m``,
    ``reflection_loss_db``, ``co_loss_db`` and ``cross_loss_db`` float32[N, E, A] (NaN: no
    reflection). Arrays may be numpy, zarr or :class:`QuantisedView`."""

    grid: SkyGrid
    los: object
    nlos_excess_m: object
    reflection_loss_db: object
    co_loss_db: object
    cross_loss_db: object

    @property
    def az_deg(self) -> np.ndarray:
        """Cell-centre azimuths [A] of the grid, degrees."""
        return self.grid.az_deg

    @property
    def el_deg(self) -> np.ndarray:
        """Cell-centre elevations [E] of the grid, degrees."""
        return self.grid.el_deg

    @property
    def n_nodes(self) -> int:
        """Number of nodes N."""
        return self.los.shape[0]

    def lookup(self, node_idx, az_deg, el_deg) -> tuple[np.ndarray, np.ndarray]:
        """Line of sight and reflection excess at the nearest cell.

        Parameters
        ----------
        node_idx : array_like of int
            Atlas rows (nodes); broadcast with the directions.
        az_deg, el_deg : array_like
            Directions (satellite azimuth, elevation), degrees.

        Returns
        -------
        (los, excess_m) : tuple of ndarray
            bool and float (NaN: no reflection), the broadcast shape; directions below the mask
            give los False and excess NaN.
        """
        los, exc = self._select(("los", "nlos_excess_m"), node_idx, az_deg, el_deg)
        return los.astype(bool), exc

    def polar_losses(self, node_idx, az_deg, el_deg) -> tuple[np.ndarray, np.ndarray]:
        """Co- and cross-polar losses of the reflection at the nearest cell.

        Parameters
        ----------
        node_idx, az_deg, el_deg : array_like
            As :meth:`lookup`.

        Returns
        -------
        (co_loss_db, cross_loss_db) : tuple of ndarray
            dB (NaN: no reflection, or below the mask).
        """
        return self._select(("co_loss_db", "cross_loss_db"), node_idx, az_deg, el_deg)

    def _select(self, names: tuple[str, ...], node_idx, az_deg, el_deg) -> list[np.ndarray]:
        node_idx, az, el = np.broadcast_arrays(np.asarray(node_idx), az_deg, el_deg)
        i_el, i_az, inside = self.grid.cell_of(az, el)
        sel = (node_idx.ravel(), i_el.ravel(), i_az.ravel())
        out = []
        for name in names:
            arr = getattr(self, name)
            # zarr / quantised views read only the chunks that hold the requested nodes
            picked = arr[sel] if isinstance(arr, np.ndarray) else arr.get_coordinate_selection(
                sel)
            outside = False if picked.dtype == bool else np.nan
            out.append(np.where(inside.ravel(), picked, outside).reshape(node_idx.shape))
        return out


# --------------------------------------------------------------------------- storage encoding
# On disk the reflection arrays are quantised (the atlas is written once and read per route):
# excess in centimetres as uint16 (65535 = no reflection, so ≤ 655.34 m), the total loss in
# 0.05 dB as uint8 (255 = none, ≤ 12.7 dB: concrete at L1 loses ≤ 8.3 dB), the co- and
# cross-polar losses in 0.2 dB as uint8 (255 = none; saturated at 50.8 dB, a part that weak
# is 40 dB under the other). 6 bytes per cell instead of 17 before compression.
EXCESS_STEP_M, EXCESS_NONE = 0.01, np.uint16(65535)
LOSS_STEP_DB, LOSS_NONE = 0.05, np.uint8(255)
POLAR_LOSS_STEP_DB = 0.2


class QuantisedView:
    """A read-only float32 view (NaN where ``none``) over a stored integer array, numpy or zarr:
    supports slicing, ``shape`` and zarr's ``get_coordinate_selection``."""

    def __init__(self, raw, step: float, none):
        self.raw, self.step, self.none = raw, step, none

    @property
    def shape(self) -> tuple:
        """Shape of the stored array."""
        return self.raw.shape

    def _decode(self, q) -> np.ndarray:
        q = np.asarray(q)
        return np.where(q == self.none, np.nan, q * self.step).astype(np.float32)

    def __getitem__(self, key) -> np.ndarray:
        return self._decode(self.raw[key])

    def __array__(self, dtype=None, copy=None):
        return self._decode(self.raw[...]) if dtype is None else self._decode(
            self.raw[...]).astype(dtype)

    def get_coordinate_selection(self, selection) -> np.ndarray:
        """Decoded values at a zarr-style coordinate selection (tuple of index arrays)."""
        raw = self.raw
        picked = (raw.get_coordinate_selection(selection) if hasattr(
            raw, "get_coordinate_selection") else raw[selection])
        return self._decode(picked)


_BUFFERS = threading.local()


def primary_rays(nodes_enu_m: np.ndarray, grid: SkyGrid):
    """Rays from each of K nodes toward every cell centre (node-major).

    The buffer is kept per thread and grid, directions written once: the next chunk only
    rewrites the origins (a fresh 50 MB buffer per chunk costs more in page faults than the ray
    casting of its LOS rays). Valid until the same thread's next call.

    Parameters
    ----------
    nodes_enu_m : ndarray [K, 3]
        Ray origins (antenna positions), ENU m relative to the scene's
        :attr:`~stages.scene.Scene.origin_m`.
    grid : SkyGrid
        The sky cells (C of them).

    Returns
    -------
    open3d.core.Tensor [K·C, 6]
        float32 (origin, unit direction).
    """
    import open3d as o3d

    k = len(nodes_enu_m)
    key = (grid, k)
    if getattr(_BUFFERS, "key", None) != key:
        buf = np.empty((k, int(np.prod(grid.shape)), 6), dtype=np.float32)
        buf[:, :, 3:] = grid.directions()[None]
        _BUFFERS.key, _BUFFERS.buf = key, buf
    buf = _BUFFERS.buf
    _fill_origins(buf, np.asarray(nodes_enu_m, dtype=np.float32))
    return o3d.core.Tensor.from_numpy(buf.reshape(-1, 6))


@numba.njit(cache=True, nogil=True)
def _fill_origins(buf, nodes):  # pragma: no cover (compiled)
    for k in range(buf.shape[0]):
        for r in range(buf.shape[1]):
            buf[k, r, 0], buf[k, r, 1], buf[k, r, 2] = nodes[k, 0], nodes[k, 1], nodes[k, 2]


def wall_planes(scene: Scene) -> dict:
    """The plane of every triangle, for the mirror construction.

    Parameters
    ----------
    scene : Scene
        Walls vertical by construction (extruded footprints).

    Returns
    -------
    dict of ndarray [T]
        ``az_deg`` (outward-normal azimuth), ``n_x``, ``n_y`` (normal), ``offset_m`` (p·n of the
        plane's points, p relative to :attr:`Scene.origin_m`).

    Raises
    ------
    ValueError
        A wall triangle is not vertical.
    """
    walls = scene.kind == WALL
    if walls.any() and np.abs(scene.normal[walls, 2]).max() > 1e-9:
        raise ValueError("atlas reflections assume vertical walls (n_z = 0)")
    n = scene.normal
    return {"az_deg": (np.degrees(np.arctan2(n[:, 0], n[:, 1])) % 360.0),
            "n_x": n[:, 0].copy(), "n_y": n[:, 1].copy(),
            "offset_m": (scene.local(scene.vertices_m[scene.triangles[:, 0]]) * n).sum(axis=1)}


@numba.njit(cache=True, nogil=True)
def _candidates_kernel(t_hit, prim, kind, wall_az, n_x, n_y, offset, nodes, dirs, az_deg,
                       az_step, n_az, wall_kind, lift_m):  # pragma: no cover (compiled)
    """One fused pass over the primary hits; see :func:`specular_candidates`."""
    c = dirs.shape[0]
    n_el = c // n_az
    size = t_hit.size
    node, cell = np.empty(size, np.int64), np.empty(size, np.int64)
    tri = np.empty(size, np.int64)
    un, t_c = np.empty(size, np.float64), np.empty(size, np.float64)
    to_wall, to_sky = np.empty((size, 6), np.float32), np.empty((size, 6), np.float32)
    m = 0
    r = -1
    for k in range(size // c):
        for row in range(n_el):
            for col in range(n_az):
                r += 1
                pr = prim[r]
                if not np.isfinite(t_hit[r]) or kind[pr] != wall_kind:
                    continue
                # a vertical wall mirrors azimuth only: the satellite's cell in this row
                az_u = (2.0 * wall_az[pr] + 180.0 - az_deg[col]) % 360.0
                cu = row * n_az + int(np.floor(az_u / az_step)) % n_az
                nx, ny = n_x[pr], n_y[pr]
                ux, uy, uz = dirs[cu, 0], dirs[cu, 1], dirs[cu, 2]
                dot = ux * nx + uy * ny
                dist = nodes[k, 0] * nx + nodes[k, 1] * ny - offset[pr]
                if dot <= 1e-6 or dist <= 0.0:
                    continue
                t = dist / dot  # range to the specular point along v = u − 2(u·n)n
                vx, vy = ux - 2 * dot * nx, uy - 2 * dot * ny
                node[m], cell[m], tri[m], un[m], t_c[m] = k, cu, pr, dot, t
                ox, oy, oz = nodes[k, 0], nodes[k, 1], nodes[k, 2]
                to_wall[m, 0], to_wall[m, 1], to_wall[m, 2] = ox, oy, oz
                to_wall[m, 3], to_wall[m, 4], to_wall[m, 5] = vx, vy, uz
                to_sky[m, 0] = ox + t * vx + lift_m * nx
                to_sky[m, 1] = oy + t * vy + lift_m * ny
                to_sky[m, 2] = oz + t * uz
                to_sky[m, 3], to_sky[m, 4], to_sky[m, 5] = ux, uy, uz
                m += 1
    return node[:m], cell[:m], tri[:m], un[:m], t_c[:m], to_wall[:m], to_sky[:m]


def specular_candidates(scene: Scene, nodes_enu_m: np.ndarray, grid: SkyGrid, hit,
                        planes: dict | None = None) -> dict:
    """Reflection candidates from the primary hits: one per primary ray that hit a wall
    (``nodes_enu_m`` and the rays relative to the scene's ``origin_m``, as :func:`primary_rays`).

    A vertical wall mirrors azimuth only, ``az_u = 2 α_n + 180° − az_v``, and keeps the
    elevation row, so the satellite cell follows without trigonometry. Returns arrays over
    candidates: ``node``, ``cell`` (flat sky cell of the satellite), ``tri`` (the wall
    triangle), ``un`` (u_c·n), ``t_c`` (range to the specular point), ``d`` (node–plane
    distance), and the validation rays ``to_wall`` (node → specular point) and ``to_sky``
    (specular point → satellite), float32 [M, 6]. Rare duplicates (two rays mirrored into one
    cell off one wall) only repeat a validation.
    """
    planes = wall_planes(scene) if planes is None else planes
    out = _candidates_kernel(
        hit["t_hit"].numpy(), hit["primitive_ids"].numpy(), scene.kind, planes["az_deg"],
        planes["n_x"], planes["n_y"], planes["offset_m"], np.asarray(nodes_enu_m, float),
        grid.directions(), grid.az_deg, grid.az_step_deg, grid.shape[1], WALL,
        _SURFACE_OFFSET_M)
    cand = dict(zip(("node", "cell", "tri", "un", "t_c", "to_wall", "to_sky"), out,
                    strict=True))
    cand["d"] = cand["t_c"] * cand["un"]
    return cand


def validation_rays(cand: dict):
    """Open3D tensors of the candidates' validation rays.

    Parameters
    ----------
    cand : dict
        :func:`specular_candidates`.

    Returns
    -------
    (to_wall, to_sky) : tuple of open3d.core.Tensor [M, 6]
        Node → specular point, and specular point → satellite.
    """
    import open3d as o3d

    return (o3d.core.Tensor.from_numpy(cand["to_wall"]),
            o3d.core.Tensor.from_numpy(cand["to_sky"]))


@numba.njit(cache=True, nogil=True)
def _earliest_kernel(flat, value, un, t_c, tri, t2, p2, blocked, normal, best, best_un
                     ):  # pragma: no cover (compiled)
    """Per cell, the smallest excess ``best`` (inf: none) of the valid candidates and its
    u·n. Valid: the ray toward the specular point meets the candidate's wall plane at t_c, and
    the sky leg is clear."""
    for j in range(flat.size):
        if blocked[j] or not np.isfinite(t2[j]) or abs(t2[j] - t_c[j]) >= 1e-3 * t_c[j] + 0.02:
            continue
        a, b = normal[p2[j]], normal[tri[j]]
        if a[0] * b[0] + a[1] * b[1] + a[2] * b[2] <= 0.999:
            continue
        f = flat[j]
        if value[j] < best[f]:
            best[f], best_un[f] = value[j], un[j]


@numba.njit(cache=True, nogil=True)
def _finalise_kernel(best, best_un, cos_step, loss_tables, excess_out, loss_out, excess_step,
                     loss_steps, excess_none, loss_none, quantised):  # pragma: no cover
    """Write the per-cell best reflection (excess; the losses of ``loss_tables`` [L, n] by
    interpolation over cos incidence, into ``loss_out`` [L, cells]) in the float (NaN: none)
    or stored integer encoding; reset ``best`` for the next chunk."""
    beyond = 0
    last = loss_tables.shape[1] - 1
    for f in range(best.size):
        if not np.isfinite(best[f]):
            continue
        x = min(best_un[f] / cos_step, last - 1e-9)
        i = int(x)
        q = np.floor(best[f] / excess_step + 0.5)
        if quantised and q >= excess_none:
            beyond += 1
        else:
            excess_out[f] = q if quantised else best[f]
            for j in range(loss_tables.shape[0]):
                table = loss_tables[j]
                loss = table[i] + (x - i) * (table[i + 1] - table[i])
                loss_out[j, f] = (min(np.floor(loss / loss_steps[j] + 0.5), loss_none - 1)
                                  if quantised else loss)
        best[f] = np.inf
    return beyond


_SCRATCH = threading.local()


def _best_buffers(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-thread (best excess = inf, its u·n) arrays of n cells, reset by _finalise_kernel."""
    if getattr(_SCRATCH, "n", None) != n:
        _SCRATCH.n, _SCRATCH.best, _SCRATCH.un = n, np.full(n, np.inf), np.zeros(n)
    return _SCRATCH.best, _SCRATCH.un


def first_hit_counts(scene: Scene, hit, los: np.ndarray) -> dict:
    """Blocked primary rays whose first hit is the terrain (``terrain_cells``, the ground) or a
    raised structure (``structure_cells``); a key only where its count is not zero."""
    first = scene.kind[hit["primitive_ids"].numpy()[~los].astype(np.int64)]
    counts = {"terrain_cells": int((first == GROUND).sum()),
              "structure_cells": int((first == STRUCTURE).sum())}
    return {key: n for key, n in counts.items() if n}


def blocking_shares(scene: Scene, nodes_enu_m: np.ndarray, grid: SkyGrid,
                    chunk_nodes: int = 64) -> dict:
    """Per node, the share of sky cells whose direct ray first meets the terrain (the
    ground), a raised structure, or a building.

    Parameters
    ----------
    scene : Scene
    nodes_enu_m : ndarray [K, 3]
        Antenna positions, ENU m.
    grid : SkyGrid

    Returns
    -------
    dict of ndarray [K]
        ``blocked_by_terrain_fraction``, ``blocked_by_structure_fraction``,
        ``blocked_by_buildings_fraction``.
    """
    nodes = scene.local(nodes_enu_m).reshape(-1, 3)
    out = np.zeros((3, len(nodes)))
    c = int(np.prod(grid.shape))
    for i in range(0, len(nodes), chunk_nodes):
        hit = scene.raycasting.cast_rays(primary_rays(nodes[i:i + chunk_nodes], grid))
        blocked = np.isfinite(hit["t_hit"].numpy()).reshape(-1, c)
        kind = scene.kind[np.where(blocked.ravel(), hit["primitive_ids"].numpy(), 0)
                          .astype(np.int64)].reshape(-1, c)
        for j, is_kind in enumerate((kind == GROUND, kind == STRUCTURE,
                                     (kind != GROUND) & (kind != STRUCTURE))):
            out[j, i:i + chunk_nodes] = (blocked & is_kind).mean(axis=1)
    return dict(zip(("blocked_by_terrain_fraction", "blocked_by_structure_fraction",
                     "blocked_by_buildings_fraction"), out, strict=True))


def compute_chunk(scene: Scene, nodes_enu_m: np.ndarray, grid: SkyGrid,
                  planes: dict | None = None, quantised: bool = False):
    """Atlas arrays of K nodes, and the ray counts.

    Parameters
    ----------
    scene : Scene
        With its ray-casting scene.
    nodes_enu_m : ndarray [K, 3]
        Antenna positions, ENU m.
    grid : SkyGrid
        Sky cells [E, A].
    planes : dict, optional
        :func:`wall_planes` of the scene, when the caller keeps it between chunks.
    quantised : bool
        Excess and losses in the storage encoding (uint16 cm; uint8 in 0.05 dB for the total,
        0.2 dB for co/cross) instead of float32 with NaN.

    Returns
    -------
    (los, excess, losses, rays)
        ``los`` bool [K, E, A]; ``excess`` [K, E, A] (m, NaN: none); ``losses`` [3, K, E, A]
        (total, co-polar, cross-polar, dB); ``rays`` counts by kind (and
        :func:`first_hit_counts`).
    """
    rc = scene.raycasting
    planes = wall_planes(scene) if planes is None else planes
    nodes = scene.local(nodes_enu_m).reshape(-1, 3)  # ray casting in the scene's local frame
    k, c = len(nodes), int(np.prod(grid.shape))
    # 1. one ray per node and cell centre: LOS, and the first wall in every direction
    hit = rc.cast_rays(primary_rays(nodes, grid))
    los = np.isinf(hit["t_hit"].numpy())
    # 2. mirror into the sky and solve each candidate's specular path exactly
    cand = specular_candidates(scene, nodes, grid, hit, planes)
    # 3. validate: the node sees this wall at the specular point, which sees the satellite
    to_wall, to_sky = validation_rays(cand)
    hit2 = rc.cast_rays(to_wall)
    blocked = rc.test_occlusions(to_sky).numpy().astype(bool)
    # 4. per cell the earliest valid reflection
    flat, value = cand["node"] * c + cand["cell"], 2.0 * cand["d"] * cand["un"]
    best, best_un = _best_buffers(k * c)
    _earliest_kernel(flat, value, cand["un"], cand["t_c"], cand["tri"], hit2["t_hit"].numpy(),
                     hit2["primitive_ids"].numpy(), blocked, scene.normal, best, best_un)
    if quantised:
        excess = np.full(k * c, EXCESS_NONE, dtype=np.uint16)
        losses = np.full((3, k * c), LOSS_NONE, dtype=np.uint8)
    else:
        excess = np.full(k * c, np.nan, dtype=np.float32)
        losses = np.full((3, k * c), np.nan, dtype=np.float32)
    steps = np.array([LOSS_STEP_DB, POLAR_LOSS_STEP_DB, POLAR_LOSS_STEP_DB])
    beyond = _finalise_kernel(best, best_un, _COS_TABLE[1], _L1_LOSS_TABLES_DB, excess, losses,
                              EXCESS_STEP_M, steps, float(EXCESS_NONE), float(LOSS_NONE),
                              quantised)
    shape = (k, *grid.shape)
    rays = {"primary": k * c, "validation": len(flat), "sky_leg": len(flat),
            "excess_beyond_range": beyond, **first_hit_counts(scene, hit, los)}
    return los.reshape(shape), excess.reshape(shape), losses.reshape(3, *shape), rays


def compute(scene: Scene, nodes_enu_m: np.ndarray, az_step_deg: float = 1.0,
            el_step_deg: float = 1.0, el_mask_deg: float = 5.0,
            chunk_nodes: int = 64) -> Atlas:
    """In-memory atlas of N nodes (see the module docstring).

    Parameters
    ----------
    scene : Scene
        The city mesh.
    nodes_enu_m : ndarray [N, 3]
        Antenna positions, ENU m (antenna height included).
    az_step_deg, el_step_deg, el_mask_deg : float
        Sky grid, degrees (DESIGN.md defaults 1°, 1°, 5°).
    chunk_nodes : int
        Nodes per ray-casting batch.

    Returns
    -------
    Atlas
        numpy arrays, float encoding.
    """
    grid = SkyGrid(az_step_deg, el_step_deg, el_mask_deg)
    nodes = np.asarray(nodes_enu_m, dtype=float).reshape(-1, 3)
    planes = wall_planes(scene)
    parts = [compute_chunk(scene, nodes[i:i + chunk_nodes], grid, planes)
             for i in range(0, len(nodes), chunk_nodes)] or [
        (np.zeros((0, *grid.shape), bool), np.zeros((0, *grid.shape), np.float32),
         np.zeros((3, 0, *grid.shape), np.float32), {})]
    los, excess = (np.concatenate([p[j] for p in parts]) for j in range(2))
    losses = np.concatenate([p[2] for p in parts], axis=1)
    return Atlas(grid, los, excess, *losses)


def plot_node_sky(
        atlas: Atlas, node: int, path, tracks=None, title: str = ""
) -> None:  # pragma: no mutate block (on the colon's line; plotting is not science)
    """Polar map of one node's sky: LOS / reflected only / blocked, with satellite tracks.

    Parameters
    ----------
    atlas : Atlas
        The atlas.
    node : int
        Atlas row.
    path : Path
        PNG to write.
    tracks : tuple, optional
        (ids [S], az_deg [T, S], el_deg [T, S]) from the sky stage.
    title : str
        Figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    los = np.asarray(atlas.los[node])
    refl = np.isfinite(np.asarray(atlas.nlos_excess_m[node]))
    state = np.where(los, 2, np.where(refl, 1, 0))
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    g = atlas.grid
    th = np.radians(np.append(g.az_deg - g.az_step_deg / 2, 360.0))
    r = np.append(g.el_deg - g.el_step_deg / 2, 90.0)
    cmap = ListedColormap(["#444444", "#f4a300", "#bfe3ff"])
    ax.pcolormesh(th, r, state, cmap=cmap, vmin=-0.5, vmax=2.5, shading="flat")
    ax.set_rlim(90, 0)
    if tracks is not None:
        ids, az, el = tracks
        for s, prn in enumerate(ids):
            ok = np.isfinite(el[:, s]) & (el[:, s] >= g.el_mask_deg)
            if ok.any():
                ax.plot(np.radians(az[ok, s]), el[ok, s], "k-", lw=1)
                ax.annotate(prn, (np.radians(az[ok, s][-1]), el[ok, s][-1]), fontsize=7)
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(i)) for i in (2, 1, 0)]
    ax.legend(handles, ["line of sight", "reflection only", "blocked"], loc="lower left",
              bbox_to_anchor=(-0.1, -0.12), fontsize=8)
    ax.set_title(title or f"sky at node {node}", fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def sky_fractions(atlas: Atlas) -> dict:
    """Per node, the share of the sky cells above the mask that are line of sight, reflected
    only (blocked, with a wall reflection) and blocked without one.

    Returns
    -------
    dict of ndarray [N]
        ``los_fraction``, ``reflected_only_fraction``, ``blocked_fraction`` (they sum to 1).
    """
    los = np.asarray(atlas.los).reshape(atlas.n_nodes, -1)
    refl = np.isfinite(np.asarray(atlas.nlos_excess_m)).reshape(atlas.n_nodes, -1) & ~los
    return {"los_fraction": los.mean(axis=1), "reflected_only_fraction": refl.mean(axis=1),
            "blocked_fraction": 1.0 - los.mean(axis=1) - refl.mean(axis=1)}
