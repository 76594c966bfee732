"""The LTE path solver: one scene, one set of channel settings, and the propagation mechanisms
registered with it (as Sionna RT's one ``PathSolver`` with an interaction type per vertex).

A mechanism is a candidate generator: from a :class:`Link` (one transmitter, N receivers, and
what each end sees and lights) it returns :class:`~stages.lte.paths.PathGroup`\\ s, each path
with its :class:`~stages.lte.paths.Interaction` per vertex. The solver weighs every candidate
by its types (:func:`stages.lte.channel.path_gain`), drops those under the threshold, checks
the legs of the mechanisms that need it (:func:`stages.lte.walls.legs_clear`), and sorts what
is left per receiver, first arrival first. Adding a mechanism: write its generator, add it to
:data:`MECHANISMS` (and an :class:`~stages.lte.paths.Interaction` with its letter and gain
where it brings a new one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from stages.frames import C_M_S
from stages.lte import rooftop
from stages.lte.channel import (
    SceneGeometry,
    channel_table,
    edges_in_sight,
    lit_from,
    path_gain,
    seen_from,
)
from stages.lte.diffraction import edge_paths
from stages.lte.ground import Ground
from stages.lte.mirrors import edges_seen_in_walls, mirrored_pairs, walls_mirroring_edges
from stages.lte.paths import Interaction, PathGroup, Paths, labels_of
from stages.lte.settings import ChannelSettings
from stages.lte.specular import specular_paths
from stages.lte.stations import strongest_stations
from stages.lte.wall_edge import lit_relations, wall_edge_paths, walls_crossable
from stages.lte.walls import legs_clear, row_ids, subset_rows
from stages.lte.wedges import VALIDATION_OFFSET_M, Wedges
from stages.scene import Scene

MAX_PATHS = 24  # path slots per receiver × base station in the channel table (the strongest)
GEOMETRY_FIELDS = ("wall_edge_view_rays", "wall_edge_radius_m", "mirror_grid",
                   "edge_sight_radius_m", "edge_sight_spacing_m")  # what SceneGeometry derives
UNDER_ROOF_MATCH_M = 1e-3  # a D path's wedge passes this close to its string's point: that edge


@dataclass
class Link:
    """One transmitter [3] and N receivers [N, 3] (ENU m), with what each end sees and lights:
    ``seen`` and ``in_sight`` the receivers' walls and edges (CSR, :func:`seen_from`), ``lit``
    and ``lit_wedges`` the transmitter's (:func:`lit_from`; None: not needed at this depth),
    ``mirrored_dw`` the edges in the mirror of each seen wall (per position of ``seen``,
    :func:`~stages.lte.mirrors.edges_seen_in_walls`; None: found when needed),
    ``ground_rx`` each receiver's ground plane (normal [N, 3], offset [N]), the carrier
    ``frequency_hz`` (a generator may leave out candidates certainly under the path floor
    there), and ``under_roofs`` what the roofs under a single building-edge string take from
    its D, GD and DG paths (:func:`~stages.lte.rooftop.single_edge_factors`; None: nothing)."""

    tx_m: np.ndarray
    rx_m: np.ndarray
    seen: tuple
    in_sight: tuple | None
    lit: np.ndarray | None
    lit_wedges: np.ndarray | None
    mirrored_dw: tuple | None
    ground_rx: tuple
    frequency_hz: float
    under_roofs: tuple | None = None


@dataclass(frozen=True)
class Mechanism:
    """A candidate generator ``candidates(solver, link) -> [PathGroup]``, run when
    ``enabled(settings)``; ``checks_legs``: its candidates' legs are tested for occlusion (a
    taut string over the roof profile is clear in its plane by construction)."""

    name: str
    candidates: Callable[[PathSolver, Link], list[PathGroup]]
    enabled: Callable[[ChannelSettings], bool]
    checks_legs: bool = True


def _specular(solver: PathSolver, link: Link) -> list[PathGroup]:
    """The direct path and specular bounces on walls and the ground (L, W, G, WW, WG, GW, GG)."""
    lit = np.zeros(0, np.int64) if link.lit is None else link.lit
    return specular_paths(link.tx_m, link.rx_m, solver.geometry.planes, link.seen, lit,
                          solver.settings.max_reflections, link.ground_rx)


def _edge(solver: PathSolver, link: Link) -> list[PathGroup]:
    """First-order UTD diffraction: D, and GD, DG with one bounce allowed (those certainly
    under the path floor left out: :func:`stages.lte.utd.gain_bound`)."""
    s = solver.settings
    return edge_paths(link.tx_m, link.rx_m, solver.geometry.wedges, link.seen,
                      s.max_reflections >= 1, link.ground_rx, link.lit, link.lit_wedges,
                      link.in_sight, s.edge_sight_radius_m, link.frequency_hz,
                      s.path_loss_threshold_db)


def _wall_edge(solver: PathSolver, link: Link) -> list[PathGroup]:
    """A wall bounce and a diffraction: WD, DW (with the pairs seen in mirrors; those certainly
    under the path floor left out)."""
    g, s = solver.geometry, solver.settings
    mirrored = mirrored_pairs(solver.scene, g.quads, g.wedges, link.tx_m, link.rx_m, link.seen,
                              link.lit, s.mirror_grid, link.mirrored_dw,
                              solver.mirrors_from(link.tx_m, link.lit))
    return wall_edge_paths(link.tx_m, link.rx_m, g.wedges, g.planes, link.seen, link.lit,
                           link.lit_wedges, g.near, mirrored, link.in_sight, link.frequency_hz,
                           s.path_loss_threshold_db,
                           solver.lit_relations(link.tx_m, link.lit, link.lit_wedges))


def _rooftop(solver: PathSolver, link: Link) -> list[PathGroup]:
    """Over-rooftop multiple diffraction: the taut string in the vertical plane."""
    return rooftop.rooftop_groups(solver.geometry.roofs, link.tx_m, link.rx_m,
                                  solver.settings.max_diffractions,
                                  wavelength_m=C_M_S / link.frequency_hz,
                                  max_fresnel_edges=solver.settings.max_fresnel_edges)


MECHANISMS: tuple[Mechanism, ...] = (
    Mechanism("specular", _specular, lambda s: True),
    Mechanism("edge", _edge, lambda s: s.diffraction),
    Mechanism("wall_edge", _wall_edge, lambda s: s.diffraction and s.max_reflections >= 1),
    Mechanism("rooftop", _rooftop, lambda s: s.diffraction, checks_legs=False),
)


def under_roof_factor(group: PathGroup, wedges: Wedges, under_roofs: tuple, n_rx: int
                      ) -> np.ndarray:
    """The factor [M] of each path of ``group``: a path with one edge diffraction and no wall
    bounce (D, GD, DG) over the edge of its receiver's single building-edge string — its wedge
    passes through the string's point — takes ``under_roofs``' factor
    (:func:`rooftop.single_edge_factors`: the roofs under the string stand in front of that
    edge for all three); every other path 1."""
    out = np.ones(len(group))
    node, point, factor = under_roofs
    if not len(node) or not len(group) or group.interaction.shape[1] == 0:
        return out
    at = np.full(n_rx, -1, np.int64)
    at[node] = np.arange(len(node))
    edge = group.interaction == Interaction.EDGE
    row = np.flatnonzero((edge.sum(1) == 1) & ~(group.interaction == Interaction.WALL).any(1)
                         & (at[group.node] >= 0))
    j = at[group.node[row]]
    w = group.wedge[row, np.argmax(edge[row], axis=1)]
    a, u = wedges.a_m[w], wedges.b_m[w] - wedges.a_m[w]
    s = np.clip(np.einsum("ij,ij->i", point[j] - a, u) / np.einsum("ij,ij->i", u, u), 0, 1)
    on_edge = np.linalg.norm(a + s[:, None] * u - point[j], axis=1) < UNDER_ROOF_MATCH_M
    out[row[on_edge]] = factor[j[on_edge]]
    return out


def validation_points(group: PathGroup, wedges: Wedges | None) -> np.ndarray:
    """Path vertices with each EDGE diffraction point moved off its edge (of ``wedges``) into
    the exterior, where the legs' occlusion test starts and ends."""
    pts = group.points_m.copy()
    for b in range(group.interaction.shape[1]):
        d = group.interaction[:, b] == Interaction.EDGE
        if d.any():
            pts[d, b + 1] += VALIDATION_OFFSET_M * wedges.bisector(group.wedge[d, b])
    return pts


def _ground_bounces_on_plane(group: PathGroup, ground: Ground,
                             ground_rx: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Paths [M] whose every ground bounce lies on a facet of the receiver's ground plane it
    was solved in (:meth:`Ground.on_plane`)."""
    ok = np.ones(len(group), bool)
    if ground.is_flat or len(group) == 0:
        return ok
    for b in range(group.interaction.shape[1]):
        g = group.interaction[:, b] == Interaction.GROUND
        if g.any():
            node = group.node[g]
            ok[g] &= ground.on_plane(group.points_m[g, b + 1], ground_rx[0][node],
                                     ground_rx[1][node])
    return ok


class PathSolver:
    """Propagation paths in one scene under one :class:`ChannelSettings`.

    Owns the scene's derived geometry (:class:`SceneGeometry`, built here unless given), the
    lit faces of every transmitter it has traced (computed once per position), and the
    registered :data:`MECHANISMS`; and the edges each transmitter sees in the mirrors of the
    walls it lights (the WD pairs of :func:`~stages.lte.mirrors.walls_mirroring_edges`), once
    per position and lit set.

    Parameters
    ----------
    scene : Scene
        The city mesh (ENU metres).
    settings : ChannelSettings, optional
        Default: the geometry's, else the defaults.
    geometry : SceneGeometry, optional
        Reused when given; its settings' :data:`GEOMETRY_FIELDS` must be ``settings``'.
    """

    def __init__(self, scene: Scene, settings: ChannelSettings | None = None,
                 geometry: SceneGeometry | None = None):
        self.scene = scene
        self.geometry = SceneGeometry(scene, settings) if geometry is None else geometry
        self.settings = self.geometry.settings if settings is None else settings
        differ = [f for f in GEOMETRY_FIELDS
                  if getattr(self.settings, f) != getattr(self.geometry.settings, f)]
        if differ:
            raise ValueError(f"the scene geometry was derived with other {', '.join(differ)}")
        self._lit: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._mirrors: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._relations: dict[tuple, tuple] = {}

    def lit_from(self, tx_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The walls and wedges a transmitter lights (:func:`lit_from`), once per position."""
        key = tuple(np.asarray(tx_m, float).ravel())
        if key not in self._lit:
            self._lit[key] = lit_from(self.scene, self.geometry, tx_m, self.settings.rays)
        return self._lit[key]

    def mirrors_from(self, tx_m: np.ndarray, lit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The lit walls in whose mirror a transmitter sees each edge
        (:func:`~stages.lte.mirrors.walls_mirroring_edges`) and through which its image can
        reach it (:func:`~stages.lte.wall_edge.walls_crossable`), once per position and lit
        set."""
        lit = np.asarray(lit, np.int64)
        key = (*np.asarray(tx_m, float).ravel(), lit.tobytes())
        if key not in self._mirrors:
            g = self.geometry
            lit_mask = np.zeros(len(g.planes.offset), bool)
            lit_mask[lit] = True
            self._mirrors[key] = walls_crossable(
                tx_m, g.planes, g.wedges, walls_mirroring_edges(
                    self.scene, g.quads, g.wedges, tx_m, lit, self.settings.mirror_grid), lit_mask)
        return self._mirrors[key]

    def lit_relations(self, tx_m: np.ndarray, lit: np.ndarray, lit_wedges: np.ndarray | None
                      ) -> tuple:
        """:func:`~stages.lte.wall_edge.lit_relations` of a transmitter's lit walls and wedges
        and the scene's near pairs, once per position and lit set (every chunk asks)."""
        lit = np.asarray(lit, np.int64)
        extra = np.zeros(0, np.int64) if lit_wedges is None else np.asarray(lit_wedges, np.int64)
        key = (*np.asarray(tx_m, float).ravel(), lit.tobytes(), extra.tobytes())
        if key not in self._relations:
            g = self.geometry
            self._relations[key] = lit_relations(g.planes, g.wedges, lit, lit_wedges, g.near,
                                                 tx_m)
        return self._relations[key]

    def paths(self, tx_m: np.ndarray, rx_m: np.ndarray, frequency_hz: float, seen=None,
              lit: np.ndarray | None = None, lit_wedges: np.ndarray | None = None,
              mirrored_dw=None, in_sight=None) -> list[Paths]:
        """Propagation paths from one transmitter [3] to N receivers [N, 3] at
        ``frequency_hz``, first arrival first; ``seen`` and ``in_sight`` (:func:`seen_from`),
        ``lit`` and ``lit_wedges`` (:meth:`lit_from`) and ``mirrored_dw`` as in :class:`Link`,
        found here when not given.

        Returns
        -------
        One :class:`Paths` per receiver (empty where nothing reaches it).
        """
        s, g = self.settings, self.geometry
        tx = np.asarray(tx_m, dtype=float)
        rx = np.asarray(rx_m, dtype=float).reshape(-1, 3)
        if seen is None:
            seen, in_sight = seen_from(self.scene, g, rx)
        elif in_sight is None and s.diffraction:
            in_sight = edges_in_sight(self.scene, g, rx)
        if lit is None and (s.max_reflections >= 2 or (s.diffraction and s.max_reflections >= 1)):
            lit, lit_wedges = self.lit_from(tx)
        under_roofs = (rooftop.single_edge_factors(g.roofs, tx, rx, C_M_S / frequency_hz,
                                                   s.max_fresnel_edges)
                       if s.diffraction else None)
        link = Link(tx, rx, seen, in_sight, lit, lit_wedges, mirrored_dw,
                    g.ground.plane_under(rx[:, :2]), float(frequency_hz), under_roofs)
        kept = []
        for mechanism in MECHANISMS:
            if not mechanism.enabled(s):
                continue
            for group in mechanism.candidates(self, link):
                if len(group):
                    kept.append(self._weigh(group, frequency_hz, link, mechanism.checks_legs))
        return _per_receiver(kept, len(rx))

    def _weigh(self, group: PathGroup, frequency_hz: float, link: Link, check_legs: bool
               ) -> tuple[PathGroup, np.ndarray]:
        """The group's paths above the threshold (and with clear legs), with their gains."""
        s = self.settings
        group = group.subset(_ground_bounces_on_plane(group, self.geometry.ground,
                                                      link.ground_rx))
        gain = path_gain(group, frequency_hz, self.geometry.wedges, s.tx_polarization,
                         s.rx_polarization, s.path_loss_threshold_db)
        if link.under_roofs is not None:
            gain = gain * under_roof_factor(group, self.geometry.wedges, link.under_roofs,
                                            len(link.rx_m))
        strong = 20 * np.log10(np.maximum(np.abs(gain), 1e-300)) >= s.path_loss_threshold_db
        group, gain = group.subset(strong), gain[strong]
        if check_legs:
            pts = validation_points(group, self.geometry.wedges)
            ok = legs_clear(self.scene, list(pts[:, :-1].transpose(1, 0, 2)),
                            list(pts[:, 1:].transpose(1, 0, 2)))
            group, gain = group.subset(ok), gain[ok]
        return group, gain


def _per_receiver(kept: list[tuple[PathGroup, np.ndarray]], n_rx: int) -> list[Paths]:
    """The weighed groups' paths sorted by receiver, then delay; vertices NaN-padded to the
    longest (at least 2)."""
    n_max = max([2] + [group.interaction.shape[1] for group, _ in kept])

    def padded(a: np.ndarray, fill) -> np.ndarray:
        return np.concatenate([a, np.full((len(a), n_max - a.shape[1], *a.shape[2:]), fill,
                                          a.dtype)], 1)

    node = np.concatenate([np.zeros(0, np.int64)] + [g.node for g, _ in kept])
    length = np.concatenate([np.zeros(0)] + [g.length_m for g, _ in kept])
    gain = np.concatenate([np.zeros(0, complex)] + [gain for _, gain in kept])
    points = np.concatenate([np.zeros((0, n_max, 3))]
                            + [padded(g.points_m[:, 1:-1], np.nan) for g, _ in kept])
    kinds = np.concatenate([np.zeros((0, n_max), np.int8)]
                           + [padded(g.interaction, Interaction.NONE) for g, _ in kept])
    order = np.lexsort((length, node))
    node, length, gain, points, kinds = (a[order] for a in (node, length, gain, points, kinds))
    labels = labels_of(kinds)
    bounds = np.searchsorted(node, np.arange(n_rx + 1))
    return [Paths(length[a:b] / C_M_S, gain[a:b], labels[a:b], points[a:b], kinds[a:b])
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def propagation_paths(scene: Scene, tx_enu_m: np.ndarray, rx_enu_m: np.ndarray,
                      frequency_hz: float, max_reflections: int = ChannelSettings.max_reflections,
                      threshold_db: float = ChannelSettings.path_loss_threshold_db,
                      n_rays: int = ChannelSettings.rays,
                      geometry: SceneGeometry | None = None, seen=None,
                      lit: np.ndarray | None = None,
                      diffraction: bool = ChannelSettings.diffraction,
                      max_diffractions: int = ChannelSettings.max_diffractions,
                      tx_polarization: str = ChannelSettings.tx_polarization,
                      rx_polarization: str = ChannelSettings.rx_polarization,
                      lit_wedges: np.ndarray | None = None, mirrored_dw=None,
                      edges_in_sight=None) -> list[Paths]:
    """Propagation paths from one transmitter [3] to N receivers [N, 3], first arrival first:
    :meth:`PathSolver.paths` of a solver with these settings (DESIGN.md §4).

    Parameters
    ----------
    scene : the city mesh (ENU metres).
    tx_enu_m, rx_enu_m : antenna positions (m).
    frequency_hz : carrier (Hz).
    max_reflections, diffraction, max_diffractions, tx_polarization, rx_polarization :
        the :class:`ChannelSettings` of those names; ``threshold_db`` its
        ``path_loss_threshold_db``, ``n_rays`` its ``rays``.
    geometry : :class:`SceneGeometry` to reuse (its settings give the candidate rules).
    seen, edges_in_sight, lit, lit_wedges, mirrored_dw : what each end sees and lights
        (:class:`Link`), when the caller reuses them.

    Returns
    -------
    One :class:`Paths` per receiver (empty where nothing reaches it).
    """
    base = ChannelSettings() if geometry is None else geometry.settings
    settings = replace(base, max_reflections=max_reflections, path_loss_threshold_db=threshold_db,
                       rays=n_rays, diffraction=diffraction, max_diffractions=max_diffractions,
                       tx_polarization=tx_polarization, rx_polarization=rx_polarization)
    solver = PathSolver(scene, settings, geometry)
    return solver.paths(tx_enu_m, rx_enu_m, frequency_hz, seen, lit, lit_wedges, mirrored_dw,
                        edges_in_sight)


def trace_rows(solver: PathSolver, rx_m: np.ndarray, tx_enu_m: np.ndarray,
               tx_power_dbm: np.ndarray, frequency_hz: np.ndarray) -> dict:
    """The channel table (:func:`channel_table`, :data:`MAX_PATHS` slots) of receivers
    ``rx_m`` [K, 3] against every base station [B, 3] in range, the strongest
    ``settings.max_stations_per_node`` of each receiver traced; ``pairs_traced`` added.

    What the receivers see, and the edges in the mirrors of their walls, are found once for
    all stations; what each station lights comes from the solver's cache."""
    s, g = solver.settings, solver.geometry
    rx = np.asarray(rx_m, float).reshape(-1, 3)
    seen, in_sight = seen_from(solver.scene, g, rx)
    seen_rows = row_ids(seen[0])
    mirrored = None  # the DW pairs in the mirrors of the walls each receiver sees
    if s.diffraction and s.max_reflections >= 1:
        mirrored = edges_seen_in_walls(solver.scene, g.quads, g.wedges, rx[seen_rows], seen[1],
                                       s.mirror_grid)
    traced = strongest_stations(rx, tx_enu_m, tx_power_dbm, s.max_range_m,
                                s.max_stations_per_node)
    paths_by_bs = [[None] * len(rx) for _ in range(len(tx_enu_m))]
    for j in np.flatnonzero(traced.any(axis=0)):
        rows = np.flatnonzero(traced[:, j])
        positions = np.flatnonzero(np.isin(seen_rows, rows))  # their seen walls, in row order
        lit, lit_wedges = solver.lit_from(tx_enu_m[j])
        found = solver.paths(tx_enu_m[j], rx[rows], frequency_hz[j], subset_rows(*seen, rows),
                             lit, lit_wedges,
                             None if mirrored is None else subset_rows(*mirrored, positions),
                             subset_rows(*in_sight, rows))
        for r, path in zip(rows, found, strict=True):
            paths_by_bs[j][r] = path
    table = channel_table(paths_by_bs, rx, tx_enu_m, tx_power_dbm, MAX_PATHS)
    table["pairs_traced"] = int(traced.sum())
    return table
