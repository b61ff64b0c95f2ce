"""Checks of mesh files before and after a reader parses them: declared counts against what follows, sizes
against what a file of that length can hold, coordinates against what a head can measure.

The built-in readers (workbench.core.io.mesh_formats) call the ``check_*`` of their format on the raw bytes
before parsing, so a cut or damaged file is refused with its name instead of read as a smaller mesh (or, for
VTK, before a huge declared count is allocated); ``read_mesh`` calls ``check_extent`` on every mesh read.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from workbench.core.errors import MeshReadError
from workbench.core.geometry.mesh import Mesh

# Coordinates beyond this (file units) are no head in any unit (a head in nanometres is 2.4e8 across); larger
# values come from damage (a flipped exponent bit) and overflow the fit's squared distances.
MAX_COORDINATE = 1e12
# A mesh whose full extent is this many times the extent of its central 99.8 % of vertices has a stray vertex
# far away: a damaged file (a bit flip in a binary STL gives 2e10 for 126), not a scan.
MAX_OUTLIER_RATIO = 1000.0


def check_extent(mesh: Mesh, path: Path) -> None:
    """Refuse coordinates no head can have: overflowing (±1e308 makes the extent infinite) or a few vertices far
    from all the others."""
    v = mesh.vertices
    big = np.abs(v).max(axis=1) > MAX_COORDINATE
    if big.any():
        k = int(np.flatnonzero(big)[0])
        raise MeshReadError(f"{path}: {int(big.sum())} vertices have coordinates beyond ±{MAX_COORDINATE:g} file "
                            f"units (vertex {k}: {np.array2string(v[k], precision=3)}); no head is that large in "
                            "any unit, so the file is damaged.")
    with np.errstate(over="ignore", invalid="ignore"):
        full = v.max(axis=0) - v.min(axis=0)
    if len(v) >= 100:
        lo, hi = np.percentile(v, [0.1, 99.9], axis=0)
        core = float((hi - lo).max())
        if core > 0 and float(full.max()) > MAX_OUTLIER_RATIO * core:
            far = np.abs(v - (lo + hi) / 2).max(axis=1) > MAX_OUTLIER_RATIO * core / 2
            raise MeshReadError(f"{path}: {int(far.sum())} vertices lie far from all the others (extent "
                                f"{float(full.max()):.4g} units, while 99.8 % of the vertices span {core:.4g}); "
                                "the file is damaged (a flipped bit?) or holds stray points: remove them first.")
    if not float(full.max()) > 0:
        raise MeshReadError(f"{path}: every vertex is at the same point (zero size); the file is not a scan.")


def _body_lines(body: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per non-empty line of ``body``: token count, byte offset of its first token, and whether it ended with a
    newline. Vectorised over the bytes, so a 200 MB ASCII file takes a second, not a Python loop per line."""
    b = np.frombuffer(body, np.uint8)
    newline = b == 10
    blank = newline | (b == 32) | (b == 9) | (b == 13) | (b == 11) | (b == 12)
    start = ~blank & np.concatenate([[True], blank[:-1]]) if len(b) else np.zeros(0, bool)
    line = np.concatenate([[0], np.cumsum(newline)[:-1]]) if len(b) else np.zeros(0, np.int64)
    starts = np.flatnonzero(start)
    ids, first = np.unique(line[starts], return_index=True)
    tokens = np.bincount(line[starts], minlength=int(line[-1]) + 1 if len(b) else 0)[ids]
    ended = ids < int(newline.sum())
    return tokens, starts[first], ended


def _leading_ints(body: bytes, offsets: np.ndarray) -> np.ndarray:
    """The unsigned integer that starts at each offset (a face's corner count), up to 9 digits; -1 if none."""
    b = np.frombuffer(body + b" " * 10, np.uint8)
    value = np.zeros(len(offsets), np.int64)
    alive = np.ones(len(offsets), bool)
    digits = np.zeros(len(offsets), np.int64)
    for k in range(10):
        c = b[offsets + k].astype(np.int64) - 48
        alive &= (c >= 0) & (c <= 9)
        value = np.where(alive, value * 10 + c, value)
        digits += alive
    return np.where(digits > 0, value, -1)


def _check_counts(path: Path, what: list[str], body: bytes, counts: list, fixed: list, lists: list) -> None:
    """The lines after a PLY/OFF header against the counts it declares: for element i, ``counts[i]`` lines of
    ``fixed[i]`` tokens, or (``lists[i]``: the number of other tokens besides the list) a corner count n first and
    n corners after it. A cut file, a line cut short or a header declaring fewer faces than follow is refused."""
    tokens, offsets, ended = _body_lines(body)
    want = int(sum(counts))
    if len(tokens) != want:
        declared = ", ".join(f"{n} {name}" for name, n in zip(what, counts))
        raise MeshReadError(f"{path}: the header declares {declared} ({want} lines of data), but {len(tokens)} lines "
                            f"follow; the file is {'truncated' if len(tokens) < want else 'damaged'} (or its header "
                            "is wrong).")
    at = 0
    for name, n, width, extra in zip(what, counts, fixed, lists):
        tok, off = tokens[at:at + n], offsets[at:at + n]
        if extra is None:
            bad = np.flatnonzero(tok < width) if width < 0 else np.flatnonzero(tok != width)
            need = f"{abs(width)}{' or more' if width < 0 else ''}"
        else:
            corners = _leading_ints(body, off)
            lo, hi = extra
            bad = np.flatnonzero((corners < 3) | (tok < 1 + corners + lo) | (tok > 1 + corners + hi))
            need = "a corner count of at least 3 and that many indices"
        if len(bad):
            k = int(bad[0])
            cut = " (the file ends inside it: truncated)" if at + k == len(tokens) - 1 and not ended[-1] else ""
            raise MeshReadError(f"{path}: {name} line {k + 1} of {n} has {int(tok[k])} values, expected {need}"
                                f"{cut}; the file is damaged.")
        at += n


def check_ascii_ply(path: Path, data: bytes) -> None:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshReadError(f"{path} is not a PLY file (no 'ply' ... 'end_header' header).")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    if not any(ln.split()[:2] == ["format", "ascii"] for ln in header if ln.strip()):
        return                                              # binary: trimesh checks the sizes it reads
    names: list[str] = []
    counts: list[int] = []
    fixed: list[int] = []
    lists: list[tuple[int, int] | None] = []
    for ln in header:
        parts = ln.split()
        if parts[:1] == ["element"] and len(parts) == 3:
            try:
                n = int(parts[2])
            except ValueError:
                raise MeshReadError(f"{path}: the header line {ln.strip()!r} has no element count.") from None
            if n < 0:
                raise MeshReadError(f"{path}: the header declares {n} {parts[1]} elements.")
            names.append(parts[1])
            counts.append(n)
            fixed.append(0)
            lists.append(None)
        elif parts[:1] == ["property"] and names:
            if parts[1:2] == ["list"]:
                if lists[-1] is not None:
                    return                                  # two lists in one element: leave it to trimesh
                lists[-1] = (fixed[-1], 0)                  # (scalars before the list, scalars after it)
            elif lists[-1] is not None:
                lists[-1] = (lists[-1][0], lists[-1][1] + 1)
            else:
                fixed[-1] += 1
    for i, spec in enumerate(lists):
        if spec is not None:
            before, after = spec
            # The corner count leads the line only when no scalar comes before the list.
            fixed[i], lists[i] = (-(before + 4 + after), None) if before else (0, (after, after))
    newline = data.find(b"\n", end)
    _check_counts(path, names, data[newline + 1:] if newline >= 0 else b"", counts, fixed, lists)


def check_off(path: Path, data: bytes) -> None:
    """OFF: a keyword line (OFF, COFF, NOFF, ...), ``V F E`` counts, V vertex lines, F face lines; '#' comments."""
    kept = [ln for ln in data.split(b"\n") if ln.strip() and not ln.lstrip().startswith(b"#")]
    if not kept or not kept[0].split()[0].endswith(b"OFF"):
        raise MeshReadError(f"{path} is not an OFF file (it does not start with OFF).")
    head = kept[0].split()
    keyword, rest = head[0], head[1:]
    if keyword not in (b"OFF", b"COFF", b"NOFF", b"CNOFF", b"NCOFF"):
        return                                              # rare variants (STOFF, 4OFF, nOFF): left to trimesh
    body_from = 1
    if not rest:
        rest, body_from = (kept[1].split() if len(kept) > 1 else []), 2
    try:
        nv, nf = int(rest[0]), int(rest[1])
    except (IndexError, ValueError):
        raise MeshReadError(f"{path}: the OFF header has no 'vertices faces edges' counts.") from None
    if nv < 0 or nf < 0:
        raise MeshReadError(f"{path}: the OFF header declares {nv} vertices and {nf} faces.")
    body = b"\n".join(kept[body_from:]) + (b"\n" if data.rstrip(b" \t\r").endswith(b"\n") else b"")
    plain = keyword == b"OFF"
    _check_counts(path, ["vertices", "faces"], body, [nv, nf], [3 if plain else -3, 0], [None, (0, 4)])


def check_binary_stl(path: Path, data: bytes) -> None:
    """A binary STL is 84 bytes and 50 per triangle, the count at byte 80: anything else is cut or damaged."""
    if len(data) >= 84:
        count = int.from_bytes(data[80:84], "little")
        if 84 + 50 * count == len(data):
            return
    if data[:5].lower() == b"solid" and (b"facet" in data[:4096].lower() or len(data) < 84):
        return                                              # ASCII STL (trimesh parses and checks it)
    if len(data) < 84:
        raise MeshReadError(f"{path} is {len(data)} bytes: too short for a binary STL (84 bytes of header) and not "
                            "an ASCII STL; the file is truncated or not an STL.")
    raise MeshReadError(f"{path}: the binary STL header declares {count} triangles, which take {84 + 50 * count} "
                        f"bytes, but the file has {len(data)}; the file is truncated or damaged.")


# Counts a VTK file may declare: a head scan has a few million points; VTK allocates what a file declares before
# reading it (a huge count aborts the process with std::bad_alloc), so counts are checked first.
MAX_VTK_POINTS = 50_000_000
MAX_VTK_CELLS = 100_000_000
DEFLATE_MAX_RATIO = 1032           # zlib cannot compress more than this: a larger claim is a lie
_VTP_COUNT = re.compile(rb'NumberOf(Points|Verts|Lines|Strips|Polys|Cells|Tuples|Components)\s*=\s*["\']\s*([-+]?\d+)')
_LEGACY_COUNT = re.compile(rb"(?m)^[ \t]*(POINTS|VERTICES|LINES|POLYGONS|TRIANGLE_STRIPS|CELLS|CELL_TYPES)[ \t]+"
                           rb"(\d+)(?:[ \t]+(\d+))?")


def check_vtk_counts(path: Path, data: bytes) -> None:
    """Refuse declared counts that no file of this size can hold, before VTK allocates them."""
    compressed = b"compressor=" in data[:4096]
    room = len(data) * (DEFLATE_MAX_RATIO if compressed else 1)
    for match in _VTP_COUNT.finditer(data):
        what, n = match.group(1).decode(), int(match.group(2))
        limit = MAX_VTK_POINTS if what in ("Points", "Tuples") else MAX_VTK_CELLS
        if n < 0 or n > limit or (what != "Components" and n > room):
            raise MeshReadError(f"{path} declares NumberOf{what}=\"{n}\", which a {len(data)}-byte file cannot hold "
                                f"(at most {min(limit, room)}); the file is damaged.")
    for match in _LEGACY_COUNT.finditer(data):
        what, n = match.group(1).decode(), int(match.group(2))
        size = int(match.group(3)) if match.group(3) and what != "POINTS" else n
        limit = MAX_VTK_POINTS if what == "POINTS" else MAX_VTK_CELLS
        # every value takes at least one byte (ASCII "0 " two, binary four)
        if n > limit or (3 * n if what == "POINTS" else size) > len(data):
            raise MeshReadError(f"{path} declares {what} {n}{f' {size}' if size != n else ''}, which a "
                                f"{len(data)}-byte file cannot hold; the file is damaged or truncated.")


def check_vtk_cells(path: Path, data) -> None:
    """Every cell of what a VTK reader returned must name existing points. VTK's legacy reader reports damage inside
    its sub-reader (an "Unrecognized keyword" its caller never sees) and returns cells with garbage point ids,
    on which VTK's filters crash the process (SIGSEGV); checked here, before any filter runs."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    n = data.GetNumberOfPoints()
    if hasattr(data, "GetPolys"):
        arrays = [data.GetVerts(), data.GetLines(), data.GetPolys(), data.GetStrips()]
    elif hasattr(data, "GetCells") and data.GetCells() is not None:
        arrays = [data.GetCells()]
    else:
        return
    for cells in arrays:
        if cells is None or cells.GetNumberOfCells() == 0:
            continue
        ids = vtk_to_numpy(cells.GetConnectivityArray())
        offsets = vtk_to_numpy(cells.GetOffsetsArray())
        if len(ids) and (ids.min() < 0 or ids.max() >= n) or len(offsets) and (
                offsets[0] != 0 or offsets[-1] != len(ids) or (offsets[1:] < offsets[:-1]).any()):
            raise MeshReadError(f"{path}: its cells refer to points that do not exist ({n} points); the file is "
                                "damaged.")
