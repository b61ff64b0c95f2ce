"""Geometry on numpy arrays: triangle meshes, closest points and rays, warps, similarity transforms."""
