"""scene step: buildings → the triangle mesh Open3D ray-casts (PLY + per-triangle arrays)."""

from __future__ import annotations

from pathlib import Path

from pipeline.steps.base import Context, Step, step_sources
from stages import scene as scene_mod


def build(ctx: Context) -> dict:
    """Extrude the city's footprints over a ground plane; returns triangle counts by kind."""
    b = ctx.upstream("city").buildings
    scene = scene_mod.scene_from_footprints(
        list(b.geometry), b["height_m"].to_numpy(), ctx.cfg.scene.ground_margin_m,
        base_m=b["base_m"].to_numpy(), building_ids=b["building_id"].to_numpy())
    scene.save(ctx.out_dir / "scene.ply", ctx.out_dir / "scene.npz")
    kinds = {k: int((scene.kind == v).sum()) for k, v in scene_mod.KINDS.items()}
    return {"triangles": scene.n_triangles, "vertices": len(scene.vertices_m), **kinds}


def load_scene(d: Path) -> scene_mod.Scene:
    """The scene artifact of folder ``d``."""
    return scene_mod.Scene.load(d / "scene.ply", d / "scene.npz")


def warm_scene(d: Path) -> scene_mod.Scene:
    """A scene loaded from its artifact with its BVH built (so worker threads only query it)."""
    return load_scene(d).build_bvh()


STEP = Step("scene", ("city",), ("scene",), step_sources(__name__, "scene"), build, load_scene,
            files=("scene.ply", "scene.npz"),
            describe=lambda s: f"{s['triangles']} triangles ({s['wall']} wall, "
                               f"{s['roof']} roof)")
