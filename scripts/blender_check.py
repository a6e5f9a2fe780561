"""Blender's reading of a BVH: import it with Blender's own importer and write every bone's head per frame.

Run with Blender as a Python module (``make install-blender``)::

    .venv-blender/bin/python scripts/blender_check.py prediction.bvh heads.npz [--render frame.png --frame 40]

The importer gets its options explicitly: ``axis_forward='-Z'``, ``axis_up='Y'`` (the BVH is Y up; Blender
is Z up, so a BVH point (x, y, z) lands at (x, -z, y)), ``global_scale=0.01`` (the BVH is in centimetres,
Blender in metres), ``rotate_mode='NATIVE'`` (each joint's own Euler order), ``frame_start=1`` (BVH frame i
is Blender frame i + 1), ``update_scene_fps=True``. Output ``.npz``: ``names`` (B,) the bones, ``heads``
(F, B, 3) ``matrix_world @ pose_bone.head`` after ``scene.frame_set(i + 1)``, metres in Blender's frame,
``fps`` () the scene's frame rate after the import. ``--render`` also renders one BVH frame with Workbench (:func:`render`).
"""

from __future__ import annotations

import argparse
import sys

import bpy
import numpy as np
from mathutils import Vector


def import_bvh(path: str) -> bpy.types.Object:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_anim.bvh(filepath=path, axis_forward="-Z", axis_up="Y", global_scale=0.01,
                                     rotate_mode="NATIVE", frame_start=1, use_fps_scale=False,
                                     update_scene_fps=True, update_scene_duration=True)
    if result != {"FINISHED"}:
        raise SystemExit(f"blender_check: the BVH importer returned {result} for {path}")
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(armatures) != 1:
        raise SystemExit(f"blender_check: expected one armature after importing {path}, found {len(armatures)}")
    return armatures[0]


def bvh_frame_count(path: str) -> int:
    """The ``Frames:`` line of the file (Blender's scene end is set one frame later than the last)."""
    with open(path) as f:
        for line in f:
            if line.startswith("Frames:"):
                return int(line.split()[1])
    raise SystemExit(f"blender_check: no 'Frames:' line in {path}")


def bone_heads(arm: bpy.types.Object, frames: int) -> tuple[list[str], np.ndarray]:
    scene = bpy.context.scene
    names = [b.name for b in arm.pose.bones]
    heads = np.empty((frames, len(names), 3))
    for i in range(frames):
        scene.frame_set(i + 1)
        for k, name in enumerate(names):
            heads[i, k] = arm.matrix_world @ arm.pose.bones[name].head
    return names, heads


def _stick(a: Vector, b: Vector, radius: float, material: bpy.types.Material) -> None:
    """A cylinder from ``a`` to ``b``."""
    bpy.ops.mesh.primitive_cylinder_add(radius=radius, depth=(b - a).length, location=(a + b) / 2, vertices=16)
    obj = bpy.context.active_object
    obj.rotation_euler = (b - a).to_track_quat("Z", "Y").to_euler()
    obj.data.materials.append(material)


def render(arm: bpy.types.Object, frame: int, path: str, size: int) -> None:
    """One frame with Workbench (CPU, no window): the posed armature drawn as sticks from each bone's head to
    its children's heads, on a floor, seen from the front-left."""
    scene = bpy.context.scene
    scene.frame_set(frame + 1)
    world = arm.matrix_world
    heads = {b.name: world @ b.head for b in arm.pose.bones}
    material = bpy.data.materials.new("bone")
    material.diffuse_color = (0.85, 0.45, 0.15, 1.0)
    for bone in arm.pose.bones:
        for end in (heads[c.name] for c in bone.children):  # end sites are no predicted joints: not drawn
            if (end - heads[bone.name]).length > 1e-3:
                _stick(heads[bone.name], end, 0.022, material)
    points = np.array([list(v) for v in heads.values()])
    low, high = points.min(0), points.max(0)
    centre = Vector(((low + high) / 2).tolist())
    bpy.ops.mesh.primitive_plane_add(size=30, location=(centre.x, centre.y, float(low[2]) - 0.03))
    height = float(high[2] - low[2])
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.location = centre + Vector((-1.0 * height, -2.1 * height, 0.3 * height))
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.lens = 50
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "MATERIAL"
    scene.display.shading.show_shadows = True
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bvh")
    parser.add_argument("output")
    parser.add_argument("--render", default=None, help="also render one frame to this PNG")
    parser.add_argument("--frame", type=int, default=0, help="the BVH frame to render (0-based)")
    parser.add_argument("--size", type=int, default=480, help="render width and height in pixels")
    args = parser.parse_args(argv)
    arm = import_bvh(args.bvh)
    scene = bpy.context.scene
    frames = bvh_frame_count(args.bvh)
    names, heads = bone_heads(arm, frames)
    np.savez(args.output, names=np.array(names), heads=heads, fps=np.float64(scene.render.fps / scene.render.fps_base))
    print(f"blender_check: {len(names)} bones x {frames} frames -> {args.output}")
    if args.render:
        render(arm, args.frame, args.render, args.size)
        print(f"blender_check: rendered BVH frame {args.frame} -> {args.render}")


if __name__ == "__main__":
    main(sys.argv[1:])
