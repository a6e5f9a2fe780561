"""The ground floor: the 17-joint skeleton, the camera model, projection to pixels, axis conversions.

Every other drpose package may import geometry; geometry imports no other drpose package.
"""
