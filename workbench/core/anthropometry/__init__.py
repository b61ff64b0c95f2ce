"""Anthropometry (paper §7.1): norm tables of landmark measurements and the measurement engine."""
from workbench.core.anthropometry.norms import (
    Measurement,
    Norm,
    NormSet,
    NormTable,
    load_norms,
    load_table,
    parse_table,
    read_table,
)

__all__ = ["Measurement", "Norm", "NormSet", "NormTable", "load_norms", "load_table", "parse_table", "read_table"]
