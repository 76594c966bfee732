"""Every setting of the LTE channel, once: :class:`ChannelSettings` (the scenario's ``[lte]``
section is this class plus its base-station file and chunk size, ``pipeline.config``)."""

from __future__ import annotations

from dataclasses import dataclass

from stages.settings import setting


@dataclass(frozen=True)
class ChannelSettings:
    """The base stations' defaults, the ray tracer's depth and candidate rules, the antennas'
    polarisations and the received-path threshold; each default with its source.

    The five candidate-rule defaults were measured against Sionna RT (``bench/lte_vs_sionna.py``,
    2026-12-21/22, on the Helsinki validation patches and the demo's first 401 nodes); their
    figures are in each field's ``doc``.
    """

    default_height_m: float = setting(30.0, 0.0, 1000.0, doc="antenna height when the file "
                                      "has none")
    tx_power_dbm: float = setting(46.0, -30.0, 80.0, doc="eNodeB 40 W (3GPP TS 36.104 wide "
                                  "area)")
    frequency_hz: float = setting(2.1e9, 4e8, 6e9, doc="band 1 downlink; the seed's carrier")
    max_reflections: int = setting(2, 0, 2, doc="specular bounces per path, walls and ground "
                                   "alike (Sionna RT's max_depth for the same paths)")
    diffraction: bool = setting(True, doc="first-order UTD edge diffraction (D, GD, DG, WD, DW) "
                                "and over-rooftop multiple diffraction")
    max_diffractions: int = setting(8, 1, 64, doc="most roof edges on an over-rooftop path; 8 "
                                    "covers the demo's strings (longest 7 within 3 km)")
    max_fresnel_edges: int = setting(
        16, 0, 64, doc="most wall tops under an over-rooftop string, within its first Fresnel "
        "zone, that its Vogler loss counts (rows of equal roofs); 16 covers the demo's strings "
        "(most 12)")
    wall_edge_view_rays: int = setting(
        1000, 0, 100_000, doc="WD/DW paths: walls an edge sees (first hits of this many rays "
        "over the sphere, ≈ 6.4° apart, from points every 10 m along it) are tried beyond the "
        "seen-and-lit rule (0: off); Sionna RT's paths found on the Helsinki patches "
        "88.9/89.3/83.2 % without, 94.1/89.9/86.0 % at 500, 94.5/90.1/87.0 % at 1,000 and "
        "2,000, 94.5/90.1/87.4 % at 4,000")
    wall_edge_radius_m: float = setting(
        0.0, 0.0, 10000.0, doc="WD/DW paths: walls and edges this close in plan are tried too "
        "(0: off); the view rule finds what 60 m found (94.5/90.1/86.9 %) and the demo's "
        "received pairs are the same with and without it")
    mirror_grid: int = setting(
        8, 0, 64, doc="WD/DW paths: the edges each end sees in a wall's mirror (rays from its "
        "image through a grid of this many points per side of the wall) are tried too (0: "
        "off); Sionna RT's paths formed on Helsinki 75 %: 98.2 % without, 98.8 / 99.2 / 99.6 / "
        "99.6 % at 4 / 6 / 8 / 12")
    edge_sight_radius_m: float = setting(
        300.0, 0.0, 100_000.0, doc="edges by aimed rays: each node aims at the edges whose "
        "midpoint is within this plan distance, each base station at every edge; an edge in "
        "sight counts as seen or lit (0: off); the validated patches' extent (the farthest "
        "diffraction point of a Sionna RT path found only by aiming is 197 m from its "
        "receiver); Sionna RT's paths formed on the patches 99.4 / 99.8 / 99.6 % without, "
        "all with")
    edge_sight_spacing_m: float = setting(
        4.0, 0.25, 100.0, doc="the longest piece of edge per aimed ray; the demo keeps "
        "10,892 / 10,884 / 10,863 paths on its first 401 nodes at 2 / 4 / 8 m, and 4 m costs "
        "half the rays of 2 m (median edge 10.5 m)")
    tx_polarization: str = setting("V", choices=("V", "H"), doc="eNodeB antennas are mostly "
                                   "vertical or ±45° slant; V as the seed's ray tracing")
    rx_polarization: str = setting("V", choices=("V", "H"), doc="vehicle monopole: vertical")
    path_loss_threshold_db: float = setting(-130.0, -250.0, 0.0, doc="paths with a power gain "
                                            "under this are dropped (seed)")
    max_range_m: float = setting(3000.0, 10.0, 1e5, doc="farther base stations are not "
                                 "received")
    max_stations_per_node: int = setting(
        8, 1, 1000, doc="stations traced per node, the strongest in range by free-space "
        "estimate: a UE measures at least 8 intra-frequency cells (3GPP TS 36.133 §8.1.2.2.1); "
        "more multiply the MHSS fault modes")
    rays: int = setting(200000, 1000, 100000000, doc="rays shot per base station (SBR) to "
                        "find the walls it lights")
