"""The bundled reference heads, and the written rules the build script places their landmarks and skull by."""
from workbench.core.reference.heads import load_head_or_reference, load_reference, reference_head_path

__all__ = ["load_head_or_reference", "load_reference", "reference_head_path"]
