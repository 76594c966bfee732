"""The atlas's sky grid and its arrays, their storage encoding and decoded views, and a
node's sky plot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.frames import unit_from_azel


@dataclass(frozen=True)
class SkyGrid:
    """Regular az/el cells above the mask; cell centres ``az_deg`` [A] and ``el_deg`` [E]."""

    az_step_deg: float = 1.0  # DESIGN.md §3: 1° × 1° cells
    el_step_deg: float = 1.0
    el_mask_deg: float = 5.0  # DESIGN.md §3 elevation mask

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

    def read_rows(self, i0: int, i1: int) -> Atlas:
        """Nodes i0..i1 read into memory, a :class:`QuantisedView` kept encoded: a lookup then
        decodes only the cells it picks (a chunk's lookups touch a few per cent of its cells;
        decoding all of them had been a tenth of the integrity stage)."""
        def rows(arr):
            if isinstance(arr, QuantisedView):
                return QuantisedView(np.asarray(arr.raw[i0:i1]), arr.step, arr.none)
            return np.asarray(arr[i0:i1])

        return Atlas(self.grid, rows(self.los), rows(self.nlos_excess_m),
                     rows(self.reflection_loss_db), rows(self.co_loss_db),
                     rows(self.cross_loss_db))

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
