"""Path containers of the LTE channel: the interaction types, a group of geometrically solved
paths (:class:`PathGroup`, many receivers) and the per-receiver result (:class:`Paths`).

Every path vertex between the ends carries an :class:`Interaction` (as Sionna RT's
``InteractionType``); a path's label (``"L"``, ``"WG"``, ``"DDD"``, …) is derived from them
(:func:`labels_of`), never parsed back.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from stages.frames import C_M_S


class Interaction(IntEnum):
    """What happens at a path vertex (int8 in the arrays)."""

    NONE = 0  # padding: the path has fewer vertices
    WALL = 1  # specular reflection on a wall (Fresnel, TE/TM)
    GROUND = 2  # specular reflection on the ground (Fresnel, TE/TM)
    EDGE = 3  # UTD diffraction at a wedge of the mesh (``PathGroup.wedge`` names it)
    ROOF = 4  # a roof edge of an over-rooftop string (stages.lte.rooftop)
    CREST = 5  # a terrain sample of an over-rooftop string: a run of them is one crest


LETTER = {Interaction.WALL: "W", Interaction.GROUND: "G", Interaction.EDGE: "D",
          Interaction.ROOF: "D", Interaction.CREST: "D"}
STRING = (Interaction.ROOF, Interaction.CREST)  # the vertices of an over-rooftop string
DIFFRACTING = (Interaction.EDGE, *STRING)


def run_starts(interaction: np.ndarray) -> np.ndarray:
    """bool [M, K]: the vertices that begin an interaction — every one but a CREST that
    follows a CREST (a run of terrain samples on a string is one rounded crest)."""
    crest = interaction == Interaction.CREST
    follows = np.zeros_like(crest)
    follows[:, 1:] = crest[:, 1:] & crest[:, :-1]
    return (interaction != Interaction.NONE) & ~follows


def diffraction_count(interaction: np.ndarray) -> np.ndarray:
    """int [M]: the diffractions of each path (EDGE and ROOF vertices, and each run of CREST
    vertices), from its interaction types [M, K]."""
    interaction = np.asarray(interaction)
    return (run_starts(interaction) & np.isin(interaction, DIFFRACTING)).sum(-1)


def labels_of(interaction: np.ndarray) -> np.ndarray:
    """Labels str [M] of paths with interaction types [M, K]: ``"L"`` for the direct path,
    else one letter per interaction in path order (``W`` wall, ``G`` ground, ``D`` an edge:
    a wedge, a roof edge or a terrain crest)."""
    interaction = np.asarray(interaction, np.int8)
    starts = run_starts(interaction)
    width = max(8, interaction.shape[1])
    letters = np.full(interaction.shape, "", dtype="<U1")
    for kind, letter in LETTER.items():
        letters[(interaction == kind) & starts] = letter
    joined = np.full(len(interaction), "", dtype=f"<U{width}")
    for column in letters.T:  # column by column: a batched join of every path's letters
        joined = np.char.add(joined, column)
    return np.where(joined == "", "L", joined).astype(f"<U{width}")


@dataclass
class PathGroup:
    """Geometrically exact paths with K interactions each, for many receivers.

    ``node`` int[M] receiver index; ``points_m`` [M, K+2, 3] the vertices tx, interaction
    points in path order, rx (images unfolded: these are the physical points);
    ``interaction`` int8 [M, K] the :class:`Interaction` at each; ``normal`` [M, K, 3] the
    surface normal of each reflection (NaN elsewhere); ``wedge`` int[M, K] the wedge index of
    each EDGE diffraction (−1 elsewhere); ``profile_m`` [M, K+2, 2] or None: for paths solved
    in the vertical plane through both ends (over-rooftop strings), each vertex's (distance
    along the ground track from the transmitter, height), the exact geometry of that solution;
    ``fresnel_m`` [M, C, 2] or None: for those strings, the edges under the string within its
    first Fresnel zone (distance, height), which their loss counts and their geometry does not
    pass.
    """

    node: np.ndarray
    points_m: np.ndarray
    interaction: np.ndarray
    normal: np.ndarray
    wedge: np.ndarray
    profile_m: np.ndarray | None = None
    fresnel_m: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.node)

    def subset(self, keep: np.ndarray) -> PathGroup:
        """The paths where ``keep`` (bool [M] or indices) holds."""
        return PathGroup(self.node[keep], self.points_m[keep], self.interaction[keep],
                         self.normal[keep], self.wedge[keep],
                         None if self.profile_m is None else self.profile_m[keep],
                         None if self.fresnel_m is None else self.fresnel_m[keep])

    @property
    def label(self) -> np.ndarray:
        """str [M], from the interaction types (:func:`labels_of`)."""
        return labels_of(self.interaction)

    @property
    def length_m(self) -> np.ndarray:
        """Unfolded path length [M] (m): the sum of the straight legs (in the profile plane
        where the paths were solved there)."""
        if self.profile_m is not None:
            d, z = self.profile_m[..., 0], self.profile_m[..., 1]
            return np.hypot(np.diff(d, axis=1), np.diff(z, axis=1)).sum(1)
        return np.linalg.norm(np.diff(self.points_m, axis=1), axis=2).sum(1)


@dataclass
class Paths:
    """Propagation paths of one receiver, first arrival first: ``delay_s`` [L], complex
    ``gain`` [L] (received co-polar amplitude relative to an isotropic 1 W transmitter),
    ``label`` str[L] (:func:`labels_of`: ``"L"`` direct; then one letter per interaction in
    path order: ``G`` ground, ``W`` wall, ``D`` edge diffraction), ``points_m`` [L, K, 3], the
    interaction points in path order (NaN where the path has fewer than K), and
    ``interaction`` int8 [L, K] their :class:`Interaction` (NONE there)."""

    delay_s: np.ndarray
    gain: np.ndarray
    label: np.ndarray
    points_m: np.ndarray
    interaction: np.ndarray


def diffracted_group(tx, rx, node, wedge, kinds: tuple, points, normals) -> PathGroup:
    """A PathGroup of one diffraction (at wedges ``wedge`` [M]) and at most one bounce:
    ``kinds`` the :class:`Interaction` of each vertex in path order, ``points`` and
    ``normals`` (None at the diffraction) per vertex."""
    m, nk = len(node), len(points)
    verts = np.concatenate([np.broadcast_to(tx, (m, 1, 3)), np.stack(points, 1).reshape(m, nk, 3),
                            rx[node][:, None]], 1)
    normal = np.full((m, nk, 3), np.nan)
    wedges = np.full((m, nk), -1, np.int64)
    for b, nrm in enumerate(normals):
        if nrm is None:
            wedges[:, b] = wedge
        else:
            normal[:, b] = nrm
    interaction = np.broadcast_to(np.array(kinds, np.int8), (m, nk)).copy()
    return PathGroup(node, verts, interaction, normal, wedges)


def free_space_gain(length_m, frequency_hz: float) -> np.ndarray:
    """Amplitude gain λ / (4π L) of free space (Friis).

    Parameters
    ----------
    length_m : array_like
        Unfolded path length, m.
    frequency_hz : float
        Carrier, Hz.

    Returns
    -------
    ndarray
    """
    return (C_M_S / frequency_hz) / (4.0 * np.pi * np.asarray(length_m, dtype=float))
