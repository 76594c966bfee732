"""Terrain: a digital elevation model read, repaired and meshed into the scene's ENU frame.

Readers: SRTM ``.hgt`` / ``.hgt.zip`` (NASA SRTM v3 layout: 1201² or 3601² big-endian int16,
row 0 the tile's north edge, the name its south-west corner, −32768 void; read with numpy, the
format being a bare array) and GeoTIFF in geographic coordinates (e.g. Copernicus GLO-30, read
with rasterio). Voids are filled from their valid neighbours, ring by ring, and counted.

Mesh: every DEM post inside the area, and beyond it out to the horizon distance posts on nested
sub-grids of stride 2^L, L = ⌊log2(d tan α / cell)⌋ at distance d from the area, so that a
decimated ridge moves by at most the angle α (:data:`TERRAIN_ANGLE_DEG`) seen from the area; the
posts are triangulated together (one Delaunay triangulation: no cracks between levels) and
placed in the true local ENU frame (geodetic → ECEF → ENU), so the Earth's curvature drop,
d²/2R, is in the geometry. DEM heights are above the geoid (EGM96 for SRTM); they are used as
ellipsoidal heights, i.e. the geoid–ellipsoid separation is taken as constant over the area
(it varies by < 1 m over 20 km in EGM96 outside steep geoid gradients), which shifts the whole
scene vertically by that constant and leaves every relative geometry unchanged.

:class:`TerrainSurface` answers "how high is the ground here, and which facet is it" for the
other stages (node and antenna heights, building bases, the LTE ground bounce), from the same
triangles the ray caster sees.
"""

from __future__ import annotations

import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

from stages.frames import EnuFrame
from stages.scene import local_origin_m

SRTM_VOID = -32768
TERRAIN_HORIZON_M = 20000.0  # issue 16: ridges 20 km out still mask a few degrees of sky
TERRAIN_ANGLE_DEG = 0.5  # decimation error seen from the area: half a default (1°) atlas cell


class TerrainError(ValueError):
    """A DEM that cannot be used; the message names the file."""


@dataclass
class Dem:
    """A geographic elevation grid (posts at cell centres).

    Attributes
    ----------
    heights_m : float64[R, C]   metres above the geoid, row 0 the northernmost
    lat_deg : float64[R]        post latitudes, descending
    lon_deg : float64[C]        post longitudes, ascending
    voids_filled : int          void posts filled from their neighbours
    source : str                the file
    """

    heights_m: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    voids_filled: int
    source: str

    def height_at(self, lat_deg, lon_deg) -> np.ndarray:
        """Bilinear height (m) at geodetic points; NaN outside the grid."""
        lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
        r, c = len(self.lat_deg) - 1, len(self.lon_deg) - 1
        fi = (self.lat_deg[0] - lat) / (self.lat_deg[0] - self.lat_deg[-1]) * r
        fj = (lon - self.lon_deg[0]) / (self.lon_deg[-1] - self.lon_deg[0]) * c
        inside = (fi >= 0) & (fi <= r) & (fj >= 0) & (fj <= c)
        i0 = np.clip(np.floor(np.where(inside, fi, 0)).astype(int), 0, r - 1)
        j0 = np.clip(np.floor(np.where(inside, fj, 0)).astype(int), 0, c - 1)
        a, b = np.where(inside, fi, 0) - i0, np.where(inside, fj, 0) - j0
        h = self.heights_m
        z = ((1 - a) * (1 - b) * h[i0, j0] + (1 - a) * b * h[i0, j0 + 1]
             + a * (1 - b) * h[i0 + 1, j0] + a * b * h[i0 + 1, j0 + 1])
        return np.where(inside, z, np.nan)

    @property
    def spacing_m(self) -> tuple[float, float]:
        """Post spacing (north, east) in metres at the grid's centre latitude."""
        dlat = abs(self.lat_deg[0] - self.lat_deg[-1]) / (len(self.lat_deg) - 1)
        dlon = abs(self.lon_deg[-1] - self.lon_deg[0]) / (len(self.lon_deg) - 1)
        lat_c = np.radians(0.5 * (self.lat_deg[0] + self.lat_deg[-1]))
        return (float(np.radians(dlat) * 6371000.0),
                float(np.radians(dlon) * np.cos(lat_c) * 6371000.0))


def fill_voids(heights_m: np.ndarray, void: np.ndarray) -> tuple[np.ndarray, int]:
    """Fill void posts with the mean of their valid 8-neighbours, ring by ring inward.

    Parameters
    ----------
    heights_m : ndarray [R, C]
    void : bool ndarray [R, C]

    Returns
    -------
    (ndarray [R, C], int)
        Filled heights and the number of posts filled.
    """
    h = np.where(void, 0.0, heights_m.astype(float))
    valid = ~void
    n_void = int(void.sum())
    if n_void == valid.size:
        raise TerrainError("the DEM holds no valid height")
    while not valid.all():
        hp = np.pad(h * valid, 1)
        vp = np.pad(valid, 1).astype(float)
        total = sum(hp[1 + di:hp.shape[0] - 1 + di, 1 + dj:hp.shape[1] - 1 + dj]
                    for di in (-1, 0, 1) for dj in (-1, 0, 1))
        count = sum(vp[1 + di:vp.shape[0] - 1 + di, 1 + dj:vp.shape[1] - 1 + dj]
                    for di in (-1, 0, 1) for dj in (-1, 0, 1))
        ring = ~valid & (count > 0)
        h[ring] = total[ring] / count[ring]
        valid = valid | ring
    return h, n_void


_SRTM_NAME = re.compile(r"([NS])(\d{2})([EW])(\d{3})", re.IGNORECASE)


def read_srtm_hgt(path: str | Path) -> Dem:
    """An SRTM tile (``.hgt`` or a ``.hgt.zip`` holding one), voids filled.

    Parameters
    ----------
    path : str or Path
        File named after its south-west corner, e.g. ``N42E001.hgt.zip``.

    Returns
    -------
    Dem

    Raises
    ------
    TerrainError
        A name without the corner, a size that is neither SRTM3 nor SRTM1, an unreadable zip.
    """
    path = Path(path)
    m = _SRTM_NAME.search(path.name)
    if m is None:
        raise TerrainError(f"{path}: an SRTM file is named after its south-west corner "
                           f"(e.g. N42E001.hgt)")
    lat0 = int(m[2]) * (1 if m[1].upper() == "N" else -1)
    lon0 = int(m[4]) * (1 if m[3].upper() == "E" else -1)
    try:
        if path.suffix.lower() == ".zip":
            with zipfile.ZipFile(path) as z:
                inner = [n for n in z.namelist() if n.lower().endswith(".hgt")]
                if len(inner) != 1:
                    raise TerrainError(f"{path}: holds {len(inner)} .hgt files, not one")
                raw = z.read(inner[0])
        else:
            raw = path.read_bytes()
    except (OSError, zipfile.BadZipFile) as exc:
        raise TerrainError(f"{path}: cannot read ({exc})") from None
    n = {1201 ** 2 * 2: 1201, 3601 ** 2 * 2: 3601}.get(len(raw))
    if n is None:
        raise TerrainError(f"{path}: {len(raw)} bytes is neither an SRTM3 (1201²) nor an "
                           f"SRTM1 (3601²) tile of int16")
    grid = np.frombuffer(raw, dtype=">i2").reshape(n, n)
    heights, filled = fill_voids(grid, grid == SRTM_VOID)
    return Dem(heights, lat0 + 1 - np.arange(n) / (n - 1), lon0 + np.arange(n) / (n - 1),
               filled, str(path))


def read_geotiff(path: str | Path) -> Dem:
    """A GeoTIFF DEM in geographic coordinates (band 1, nodata as void), read with rasterio.

    Raises
    ------
    TerrainError
        Unreadable, projected (not lat/lon) or rotated rasters, naming the file.
    """
    import rasterio

    try:
        with rasterio.open(path) as src:
            if src.crs is None or not src.crs.is_geographic:
                raise TerrainError(f"{path}: CRS {src.crs} is not geographic; reproject the DEM "
                                   f"to EPSG:4326 (gdalwarp -t_srs EPSG:4326)")
            t = src.transform
            if t.b != 0 or t.d != 0:
                raise TerrainError(f"{path}: rotated rasters are not supported")
            band = src.read(1).astype(float)
            nodata = src.nodata
    except rasterio.errors.RasterioError as exc:
        raise TerrainError(f"{path}: cannot read ({exc})") from None
    void = ~np.isfinite(band) | ((band == nodata) if nodata is not None else False)
    heights, filled = fill_voids(band, void)
    rows, cols = band.shape
    lat = t.f + t.e * (np.arange(rows) + 0.5)  # pixel-is-area: posts at cell centres
    lon = t.c + t.a * (np.arange(cols) + 0.5)
    if t.e > 0:  # south-up raster: flip to north-up
        heights, lat = heights[::-1], lat[::-1]
    return Dem(heights, lat, lon, filled, str(path))


def read_dem(path: str | Path) -> Dem:
    """The DEM of ``path``, by its suffix: ``.hgt``/``.hgt.zip`` SRTM, ``.tif``/``.tiff``."""
    name = Path(path).name.lower()
    if not Path(path).is_file():
        raise TerrainError(f"{path}: no such file")
    if name.endswith((".hgt", ".hgt.zip")):
        return read_srtm_hgt(path)
    if name.endswith((".tif", ".tiff")):
        return read_geotiff(path)
    raise TerrainError(f"{path}: unknown DEM format (SRTM .hgt / .hgt.zip, GeoTIFF .tif)")


def _distance_outside(e, n, bounds) -> np.ndarray:
    """Horizontal distance (m) of points from the box (x0, y0, x1, y1); 0 inside."""
    x0, y0, x1, y1 = bounds
    return np.hypot(np.maximum(np.maximum(x0 - e, e - x1), 0),
                    np.maximum(np.maximum(y0 - n, n - y1), 0))


@dataclass
class TerrainMesh:
    """Terrain triangles in ENU metres: ``vertices_m`` [V, 3], ``triangles`` [T, 3] (CCW from
    above), and what was made: ``counts`` (posts kept per level, voids filled, clipping)."""

    vertices_m: np.ndarray
    triangles: np.ndarray
    counts: dict = field(default_factory=dict)


def terrain_mesh(dem: Dem, frame: EnuFrame, area_bounds_m, horizon_m: float = TERRAIN_HORIZON_M,
                 angle_deg: float = TERRAIN_ANGLE_DEG) -> TerrainMesh:
    """The DEM as a triangle mesh: full resolution over the area, coarser with distance.

    Parameters
    ----------
    dem : Dem
    frame : EnuFrame
        The scene's frame.
    area_bounds_m : (x0, y0, x1, y1)
        The area (map metres) kept at full resolution.
    horizon_m : float
        Terrain beyond the area out to this distance (0: the area only).
    angle_deg : float
        Decimation tolerance α seen from the area's edge (module docstring).

    Returns
    -------
    TerrainMesh
        ``counts``: ``posts``, ``posts_full`` (stride 1), ``max_stride``, ``voids_filled``,
        ``clipped_m`` (how far short of ``horizon_m`` the DEM ends, worst side; 0 if covered).

    Raises
    ------
    TerrainError
        The DEM does not cover the area.
    """
    x0, y0, x1, y1 = (float(b) for b in area_bounds_m)
    outer = (x0 - horizon_m, y0 - horizon_m, x1 + horizon_m, y1 + horizon_m)
    lon_c, lat_c = frame.map_lonlat(np.array([outer[0], outer[2], outer[0], outer[2]]),
                                    np.array([outer[1], outer[1], outer[3], outer[3]]))
    dlat = abs(dem.lat_deg[1] - dem.lat_deg[0])  # one post beyond the box on every side
    dlon = abs(dem.lon_deg[1] - dem.lon_deg[0])
    rows = np.flatnonzero((dem.lat_deg >= lat_c.min() - dlat)
                          & (dem.lat_deg <= lat_c.max() + dlat))
    cols = np.flatnonzero((dem.lon_deg >= lon_c.min() - dlon)
                          & (dem.lon_deg <= lon_c.max() + dlon))
    lon_a, lat_a = frame.map_lonlat(np.array([x0, x1, x0, x1]), np.array([y0, y0, y1, y1]))
    if not (dem.lat_deg.min() <= lat_a.min() and lat_a.max() <= dem.lat_deg.max()
            and dem.lon_deg.min() <= lon_a.min() and lon_a.max() <= dem.lon_deg.max()):
        raise TerrainError(f"{dem.source}: the DEM (lat {dem.lat_deg.min():.4f}–"
                           f"{dem.lat_deg.max():.4f}, lon {dem.lon_deg.min():.4f}–"
                           f"{dem.lon_deg.max():.4f}) does not cover the area (lat "
                           f"{lat_a.min():.4f}–{lat_a.max():.4f}, lon {lon_a.min():.4f}–"
                           f"{lon_a.max():.4f})")
    lat = dem.lat_deg[rows][:, None]
    lon = dem.lon_deg[cols][None, :]
    e, n = frame.map_en(*np.broadcast_arrays(lon, lat))
    d = _distance_outside(e, n, (x0, y0, x1, y1))
    cell_m, diag_m = min(dem.spacing_m), float(np.hypot(*dem.spacing_m))
    level = np.floor(np.log2(np.maximum(d * np.tan(np.radians(angle_deg)) / cell_m, 1.0)))
    stride = (2 ** level).astype(np.int64)
    keep = ((rows[:, None] % stride == 0) & (cols[None, :] % stride == 0)
            & (d <= horizon_m + stride * diag_m))  # one post beyond: the mesh covers the area
    ii, jj = np.nonzero(keep)
    h = dem.heights_m[rows[ii], cols[jj]]
    verts = frame.geodetic_to_enu(dem.lat_deg[rows[ii]], dem.lon_deg[cols[jj]], h)
    from scipy.spatial import Delaunay

    tri = Delaunay(verts[:, :2]).simplices.astype(np.int32)
    a, b, c = (verts[tri[:, k], :2] for k in range(3))
    ccw = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri[ccw < 0] = tri[ccw < 0][:, ::-1]
    tri = tri[np.abs(ccw) > 1e-9]
    reach = [x0 - e.min(), y0 - n.min(), e.max() - x1, n.max() - y1]
    counts = {"posts": len(verts), "posts_full": int((stride[keep] == 1).sum()),
              "max_stride": int(stride[keep].max()), "voids_filled": dem.voids_filled,
              "clipped_m": round(max(0.0, horizon_m - min(reach) - 2 * diag_m), 1),
              "triangles": len(tri)}
    return TerrainMesh(verts, tri, counts)


class TerrainSurface:
    """Height and facet of a triangulated ground under map points, by vertical ray casting on
    those triangles alone (Open3D), so that answers match what the scene's rays hit.

    Parameters
    ----------
    vertices_m : ndarray [V, 3]
    triangles : ndarray [T, 3]
        Upward-facing ground triangles (a flat scene's two ground triangles work too).
    """

    def __init__(self, vertices_m: np.ndarray, triangles: np.ndarray):
        import open3d as o3d

        self.vertices_m = np.asarray(vertices_m, float)
        self.triangles = np.asarray(triangles, np.int64)
        v = self.vertices_m[self.triangles]
        nrm = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        self.normal = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
        self.offset = np.einsum("ij,ij->i", self.normal, v[:, 0])
        self.top_m = float(self.vertices_m[:, 2].max()) + 100.0
        self._origin = local_origin_m(self.vertices_m)  # as Scene.origin_m
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor((self.vertices_m - self._origin).astype(np.float32)),
            o3d.core.Tensor(self.triangles.astype(np.uint32)))

    @property
    def is_flat(self) -> bool:
        """Every facet lies in z = 0 (the flat ground of a scene without a DEM)."""
        return bool(np.all(self.vertices_m[self.triangles][:, :, 2] == 0.0))

    def facet(self, xy_m) -> np.ndarray:
        """Index [M] of the triangle under each map point (−1 off the mesh)."""
        import open3d as o3d

        xy = np.asarray(xy_m, float).reshape(-1, 2)
        rays = np.column_stack([xy - self._origin[:2], np.full(len(xy), self.top_m)
                                - self._origin[2], np.zeros((len(xy), 2)),
                                -np.ones(len(xy))]).astype(np.float32)
        hit = self._scene.cast_rays(o3d.core.Tensor(rays))
        ids = hit["primitive_ids"].numpy().astype(np.int64)
        return np.where(np.isfinite(hit["t_hit"].numpy()), ids, -1)

    def height_m(self, xy_m) -> np.ndarray:
        """Ground height [M] (ENU up, m) under map points, on the facet's plane (float64);
        NaN off the mesh."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        f = self.facet(xy)
        nrm, off = self.normal[np.maximum(f, 0)], self.offset[np.maximum(f, 0)]
        z = (off - nrm[:, 0] * xy[:, 0] - nrm[:, 1] * xy[:, 1]) / nrm[:, 2]
        return np.where(f >= 0, z, np.nan)


def footprint_base_m(surface: TerrainSurface, footprints) -> np.ndarray:
    """Lowest ground height under each footprint [B] (m): over its rings' vertices and the
    terrain posts inside it, so a building stands on the terrain with no gap under any wall.

    Parameters
    ----------
    surface : TerrainSurface
    footprints : sequence of shapely (Multi)Polygons, map metres

    Returns
    -------
    ndarray [B]
    """
    geoms = np.asarray(footprints, dtype=object)
    coords, index = shapely.get_coordinates(geoms, return_index=True)
    base = np.full(len(geoms), np.inf)
    np.minimum.at(base, index, surface.height_m(coords))
    tree = shapely.STRtree(geoms)
    post, poly = tree.query(shapely.points(surface.vertices_m[:, :2]), predicate="within")
    np.minimum.at(base, poly, surface.vertices_m[post, 2])
    if not np.isfinite(base).all():
        raise TerrainError(f"{int((~np.isfinite(base)).sum())} footprints lie off the terrain")
    return base
