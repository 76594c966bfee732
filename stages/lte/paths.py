"""Path containers of the LTE channel: a group of geometrically solved paths of one kind
(:class:`PathGroup`, many receivers) and the per-receiver result (:class:`Paths`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.frames import C_M_S


@dataclass
class PathGroup:
    """Geometrically exact paths with K interactions each, for many receivers.

    ``node`` int[M] receiver index; ``points_m`` [M, K+2, 3] the vertices tx, interaction
    points in path order, rx (images unfolded: these are the physical points); ``normal``
    [M, K, 3] the surface normal of each reflection (NaN at diffractions); ``wedge`` int[M, K]
    the wedge index of each diffraction (−1 at reflections); ``label`` str[M] (e.g. ``"WG"``).
    """

    node: np.ndarray
    points_m: np.ndarray
    normal: np.ndarray
    wedge: np.ndarray
    label: np.ndarray

    def __len__(self) -> int:
        return len(self.node)

    def subset(self, keep: np.ndarray) -> PathGroup:
        """The paths where ``keep`` (bool [M] or indices) holds."""
        return PathGroup(self.node[keep], self.points_m[keep], self.normal[keep],
                         self.wedge[keep], self.label[keep])

    @property
    def length_m(self) -> np.ndarray:
        """Unfolded path length [M] (m): the sum of the straight legs."""
        return np.linalg.norm(np.diff(self.points_m, axis=1), axis=2).sum(1)


@dataclass
class Paths:
    """Propagation paths of one receiver, first arrival first: ``delay_s`` [L], complex
    ``gain`` [L] (received co-polar amplitude relative to an isotropic 1 W transmitter),
    ``label`` str[L] (``"L"`` direct; then one letter per interaction in path order: ``G``
    ground, ``W`` wall, ``D`` edge diffraction) and ``points_m`` [L, K, 3], the interaction
    points in path order (NaN where the path has fewer than K)."""

    delay_s: np.ndarray
    gain: np.ndarray
    label: np.ndarray
    points_m: np.ndarray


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
