"""scene step: buildings → the triangle mesh Open3D ray-casts (PLY + per-triangle arrays)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.steps.base import Context, Step, step_sources
from stages import scene as scene_mod
from stages import terrain as terrain_mod


def build(ctx: Context) -> dict:
    """Extrude the city's footprints over a ground plane, or stand them on the terrain (base at
    the lowest ground under the footprint); returns triangle counts by kind."""
    b = ctx.upstream("city").buildings
    mesh = ctx.upstream("terrain")
    footprints = list(b.geometry)
    lift = (0.0 if mesh is None else terrain_mod.footprint_base_m(
        terrain_mod.TerrainSurface(mesh.vertices_m, mesh.triangles), footprints))
    scene = scene_mod.scene_from_footprints(
        footprints, b["height_m"].to_numpy() + lift, ctx.cfg.scene.ground_margin_m,
        base_m=b["base_m"].to_numpy() + lift, building_ids=b["building_id"].to_numpy(),
        terrain=None if mesh is None else (mesh.vertices_m, mesh.triangles),
        structure=b["structure"].to_numpy() if "structure" in b else None,
        screen_width_m=ctx.cfg.scene.screen_width_m)
    scene.save(ctx.out_dir / "scene.ply", ctx.out_dir / "scene.npz")
    kinds = {k: int((scene.kind == v).sum()) for k, v in scene_mod.KINDS.items()}
    width = ctx.cfg.scene.screen_width_m
    structure = b["structure"].to_numpy() if "structure" in b else np.zeros(len(b), bool)
    screens = 0 if width <= 0 else sum(
        scene_mod.screen_line(part, width) is not None
        for geom, raised in zip(footprints, structure, strict=True) if not raised
        for part in getattr(geom, "geoms", [geom]))
    return {"triangles": scene.n_triangles, "vertices": len(scene.vertices_m), **kinds,
            "screens": int(screens)}


def load_scene(d: Path) -> scene_mod.Scene:
    """The scene artifact of folder ``d``."""
    return scene_mod.Scene.load(d / "scene.ply", d / "scene.npz")


def warm_scene(d: Path) -> scene_mod.Scene:
    """A scene loaded from its artifact with its BVH built (so worker threads only query it)."""
    return load_scene(d).build_bvh()


STEP = Step("scene", ("city", "terrain"), ("scene",), step_sources(__name__, "scene", "terrain"),
            build, load_scene,
            files=("scene.ply", "scene.npz"),
            describe=lambda s: f"{s['triangles']} triangles ({s['wall']} wall, "
                               f"{s['roof']} roof" + (f", {s['structure']} of raised structures"
                                                      if s.get("structure") else "")
                               + (f"; {s['screens']} footprints thinner than "
                                  "scene.screen_width_m as screens" if s.get("screens") else "")
                               + ")")
