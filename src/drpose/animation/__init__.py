"""BVH export of predicted poses: an animation tools such as Blender open (docs/animation.md)."""
