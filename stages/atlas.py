"""GPS visibility and single-reflection atlas: node × sky cell, by Open3D ray casting.

For every road node and every cell of a regular azimuth/elevation grid above the mask:

``los``                 the direct ray toward the cell centre is unobstructed;
``nlos_excess_m``       extra path length of the best single specular wall reflection that
                        reaches the node from a satellite at the cell centre (NaN: none);
``reflection_loss_db``  its Fresnel power loss (concrete, ITU-R P.2040, GPS L1).

Far-field (plane-wave) geometry, DESIGN.md §3 "atlas". One batch of rays from the node toward
every cell centre gives the LOS mask and the walls around the node. A ray ``v`` that first hits
a wall of outward normal ``n`` is mirrored, ``u = v − 2(v·n)n``; ``u`` is snapped to its cell
centre ``u_c``, and the specular geometry is solved exactly for ``u_c`` on that wall's plane:
arrival direction ``v_c = u_c − 2(u_c·n)n``, specular point at ``t_c = d / (u_c·n)`` (``d`` the
node's distance to the plane), excess ``2 d (u_c·n)`` (= ``t(1 − v·u)``; for a vertical wall
``2 d cos el cos Δaz``). The candidate is valid if the ray node → ``v_c`` hits that same wall
at ``t_c`` (the specular point lies on the wall and the node sees it) and the ray from the
specular point toward ``u_c`` is unobstructed. Of several valid reflections the best is the one
with the smallest excess path: the earliest reflected arrival.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.frames import F_L1_HZ, azel_from_enu, unit_from_azel
from stages.materials import reflection_loss_db
from stages.scene import WALL, Scene

_SURFACE_OFFSET_M = 0.01  # lift ray origins off a surface against self-hits (float32 Embree)


@dataclass(frozen=True)
class SkyGrid:
    """Regular az/el cells above the mask; cell centres ``az_deg`` [A] and ``el_deg`` [E]."""

    az_step_deg: float = 1.0
    el_step_deg: float = 1.0
    el_mask_deg: float = 5.0

    @property
    def az_deg(self) -> np.ndarray:
        return (np.arange(int(round(360.0 / self.az_step_deg))) + 0.5) * self.az_step_deg

    @property
    def el_deg(self) -> np.ndarray:
        n = int(np.ceil((90.0 - self.el_mask_deg) / self.el_step_deg - 1e-9))
        return np.minimum(self.el_mask_deg + (np.arange(n) + 0.5) * self.el_step_deg, 90.0)

    @property
    def shape(self) -> tuple[int, int]:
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
        i_az = np.floor(az / self.az_step_deg).astype(np.int64) % n_az
        i_el = np.floor((el - self.el_mask_deg) / self.el_step_deg).astype(np.int64)
        inside = np.isfinite(el) & (el >= self.el_mask_deg) & (el <= 90.0)
        return np.clip(i_el, 0, n_el - 1), i_az, inside


@dataclass
class Atlas:
    """Per node and sky cell: ``los`` bool[N, E, A], ``nlos_excess_m`` and
    ``reflection_loss_db`` float32[N, E, A] (NaN: no reflection). Arrays may be numpy or zarr."""

    grid: SkyGrid
    los: object
    nlos_excess_m: object
    reflection_loss_db: object

    @property
    def az_deg(self) -> np.ndarray:
        return self.grid.az_deg

    @property
    def el_deg(self) -> np.ndarray:
        return self.grid.el_deg

    @property
    def n_nodes(self) -> int:
        return self.los.shape[0]

    def lookup(self, node_idx, az_deg, el_deg) -> tuple[np.ndarray, np.ndarray]:
        """(los, excess_m) at the nearest cell for broadcastable node indices and directions.

        Directions below the mask give los False and excess NaN.
        """
        node_idx, az, el = np.broadcast_arrays(np.asarray(node_idx), az_deg, el_deg)
        i_el, i_az, inside = self.grid.cell_of(az, el)
        sel = (node_idx.ravel(), i_el.ravel(), i_az.ravel())
        if isinstance(self.los, np.ndarray):
            los, exc = self.los[sel], self.nlos_excess_m[sel]
        else:  # zarr: read only the chunks that hold the requested nodes
            los = self.los.get_coordinate_selection(sel)
            exc = self.nlos_excess_m.get_coordinate_selection(sel)
        los = np.where(inside.ravel(), los, False).reshape(node_idx.shape)
        exc = np.where(inside.ravel(), exc, np.nan).reshape(node_idx.shape)
        return los, exc


def _rays(origins: np.ndarray, directions: np.ndarray):
    import open3d as o3d

    return o3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32))


def compute_chunk(scene: Scene, nodes_enu_m: np.ndarray, grid: SkyGrid):
    """Atlas arrays (los [K, E, A], excess [K, E, A], loss [K, E, A]) and ray counts of K nodes."""
    rc = scene.raycasting
    nodes = np.asarray(nodes_enu_m, dtype=float).reshape(-1, 3)
    dirs = grid.directions()
    k, c = len(nodes), len(dirs)
    # 1. one ray per node and cell centre: LOS, and the first wall in every direction
    hit = rc.cast_rays(_rays(np.repeat(nodes, c, axis=0), np.tile(dirs, (k, 1))))
    t_hit = hit["t_hit"].numpy()
    los = np.isinf(t_hit)
    prim = np.where(los, 0, hit["primitive_ids"].numpy().astype(np.int64))
    cand = np.flatnonzero(~los & (scene.kind[prim] == WALL))
    node, tri = cand // c, prim[cand]
    n = scene.normal[tri]
    v = dirs[cand % c]
    facing = (v * n).sum(axis=1) < 0
    node, tri, n, v = node[facing], tri[facing], n[facing], v[facing]
    # 2. mirror into the sky and snap to the cell centre; solve the specular path exactly
    u = v - 2.0 * (v * n).sum(axis=1, keepdims=True) * n
    i_el, i_az, inside = grid.cell_of(*azel_from_enu(u))
    cell = i_el * grid.shape[1] + i_az
    u_c = dirs[cell]
    un = (u_c * n).sum(axis=1)
    d = ((nodes[node] - scene.vertices_m[scene.triangles[tri, 0]]) * n).sum(axis=1)
    ok = inside & (un > 1e-6) & (d > 0)
    key = np.unique(np.column_stack([node, cell, np.round(d * 1e3), np.round(n[:, :2] * 1e4)])[ok],
                    axis=0, return_index=True)[1]
    sel = np.flatnonzero(ok)[key]
    node, tri, n, u_c, un, d, cell = (a[sel] for a in (node, tri, n, u_c, un, d, cell))
    v_c = u_c - 2.0 * un[:, None] * n
    t_c = d / un
    # 3. validate: the node sees this wall at the specular point, which sees the satellite
    hit2 = rc.cast_rays(_rays(nodes[node], v_c))
    t2 = hit2["t_hit"].numpy()
    p2 = np.where(np.isinf(t2), 0, hit2["primitive_ids"].numpy().astype(np.int64))
    on_wall = (np.abs(t2 - t_c) < 1e-3 * t_c + 0.02) & ((scene.normal[p2] * n).sum(1) > 0.999)
    spec = nodes[node] + t_c[:, None] * v_c + _SURFACE_OFFSET_M * n
    blocked = rc.test_occlusions(_rays(spec, u_c)).numpy().astype(bool)
    good = on_wall & ~blocked
    excess = np.full(k * c, np.inf)
    flat = node[good] * c + cell[good]
    np.minimum.at(excess, flat, 2.0 * d[good] * un[good])
    loss = np.full(k * c, np.nan)
    best = excess[flat] == 2.0 * d[good] * un[good]
    loss[flat[best]] = reflection_loss_db(un[good][best], F_L1_HZ)
    excess[np.isinf(excess)] = np.nan
    shape = (k, *grid.shape)
    rays = {"primary": k * c, "validation": len(sel), "sky_leg": len(sel)}
    return (los.reshape(shape), excess.astype(np.float32).reshape(shape),
            loss.astype(np.float32).reshape(shape), rays)


def compute(scene: Scene, nodes_enu_m: np.ndarray, az_step_deg: float = 1.0,
            el_step_deg: float = 1.0, el_mask_deg: float = 5.0,
            chunk_nodes: int = 64) -> Atlas:
    """In-memory atlas of N nodes [N, 3] (ENU m, antenna height included); see module doc."""
    grid = SkyGrid(az_step_deg, el_step_deg, el_mask_deg)
    nodes = np.asarray(nodes_enu_m, dtype=float).reshape(-1, 3)
    parts = [compute_chunk(scene, nodes[i:i + chunk_nodes], grid)
             for i in range(0, len(nodes), chunk_nodes)] or [
        (np.zeros((0, *grid.shape), bool), *[np.zeros((0, *grid.shape), np.float32)] * 2, {})]
    return Atlas(grid, *(np.concatenate([p[j] for p in parts]) for j in range(3)))


def plot_node_sky(atlas: Atlas, node: int, path, tracks=None, title: str = "") -> None:
    """Polar map of one node's sky: LOS / reflected only / blocked, with satellite tracks.

    ``tracks``: optional (ids [S], az_deg [T, S], el_deg [T, S]) from the sky stage.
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
