"""Numerics on numpy arrays. Never imports Qt, VTK rendering, document, gui or report."""
