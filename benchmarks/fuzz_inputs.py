"""Hostile inputs against every mesh reader and the head and case files (issue 16, "Measured, not assumed").

Each format's clean file (made from the bundled reference head) is mutated N times - cut at a random point, bits
flipped, byte runs overwritten, inserted, duplicated or zeroed, numbers in the header replaced by huge, negative
or zero ones, and for zips the central directory and the manifest attacked (encryption flag, compression method,
declared sizes, duplicate manifest, hostile JSON written back with a valid digest) - and read in a forked child
limited to 1 GiB of address space and 20 s. Each try is one of:

  clean   refused with the format's error, naming the file        (wanted)
  unnamed refused with the format's error, not naming the file
  crash   any other exception (a traceback), or the child died (a signal, e.g. std::bad_alloc's abort)
  hang    no answer within the time limit
  memory  more than 1 GiB needed
  silent  a cut file read without complaint (silently wrong: a smaller mesh, a partial head)
  read    read; the mutation changed numbers the format has no checksum for (a bit in a coordinate)

    python benchmarks/fuzz_inputs.py [--per-format 100] [--seed 0] [--formats ply,stl,...]

Goal: 0 crash, 0 hang, 0 memory, 0 unnamed, 0 silent. ``variants`` and ``try_one`` are shared with the quick
seeded subset in tests/test_fuzz_inputs.py.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import platform
import re
import resource
import select
import signal
import struct
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

MESH_FORMATS = ("obj", "ply", "ascii.ply", "stl", "ascii.stl", "off", "glb", "gltf", "vtk", "vtp")
FILE_FORMATS = MESH_FORMATS + ("head", "hcase")
MEMORY_LIMIT = 1 << 30
TIME_LIMIT_S = 20.0


# ---------------------------------------------------------------- clean files


def clean_files(folder: Path) -> dict:
    """format -> path of a clean file of that format, made from the reference head's skin (or the head)."""
    from workbench.core.io.headfile import save_head
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference
    from workbench.document import Case, save_case

    head = load_reference("f")
    skin = head.skin
    tm = skin.to_trimesh()
    out = {}
    for fmt in ("obj", "ply", "stl", "glb"):
        out[fmt] = write_mesh(skin, folder / f"clean.{fmt}")
    (folder / "clean.ascii.ply").write_bytes(tm.export(file_type="ply", encoding="ascii"))
    (folder / "clean.ascii.stl").write_bytes(tm.export(file_type="stl_ascii").encode())
    (folder / "clean.off").write_text(tm.export(file_type="off"))
    out.update({"ascii.ply": folder / "clean.ascii.ply", "ascii.stl": folder / "clean.ascii.stl",
                "off": folder / "clean.off"})
    out["gltf"] = _gltf(skin, folder / "clean.gltf")
    out["vtk"], out["vtp"] = _vtk(skin, folder)
    out["head"] = save_head(head, folder / "clean.head")
    out["hcase"] = save_case(Case.from_head(head, "reference"), folder / "clean.hcase")
    return out


def _gltf(skin, path: Path) -> Path:
    import base64

    v = (skin.vertices / 1000).astype(np.float32)
    f = skin.faces.astype(np.uint32).reshape(-1)
    blob = v.tobytes() + f.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "buffers": [{"byteLength": len(blob),
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": v.nbytes},
                           {"buffer": 0, "byteOffset": v.nbytes, "byteLength": f.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3"},
                         {"bufferView": 1, "componentType": 5125, "count": len(f), "type": "SCALAR"}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}]}
    path.write_text(json.dumps(doc))
    return path


def _vtk(skin, folder: Path) -> tuple[Path, Path]:
    legacy = folder / "clean.vtk"
    with open(legacy, "w") as fh:
        fh.write(f"# vtk DataFile Version 3.0\nhead\nASCII\nDATASET POLYDATA\nPOINTS {len(skin.vertices)} double\n")
        np.savetxt(fh, skin.vertices, fmt="%.6f")
        fh.write(f"POLYGONS {len(skin.faces)} {4 * len(skin.faces)}\n")
        np.savetxt(fh, np.hstack([np.full((len(skin.faces), 1), 3), skin.faces]), fmt="%d")
    from workbench.core.io.meshio import read_mesh

    mesh, _ = read_mesh(legacy)
    xml = folder / "clean.vtp"
    n, m = len(mesh.vertices), len(mesh.faces)
    xml.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">\n<PolyData>\n'
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="0" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="{m}">\n'
        '<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">\n'
        + " ".join(f"{x:.6f}" for x in mesh.vertices.reshape(-1)) + "\n</DataArray></Points>\n<Polys>\n"
        '<DataArray type="Int64" Name="connectivity" format="ascii">\n'
        + " ".join(map(str, mesh.faces.reshape(-1))) + "\n</DataArray>\n"
        '<DataArray type="Int64" Name="offsets" format="ascii">\n'
        + " ".join(map(str, range(3, 3 * m + 1, 3))) + "\n</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n")
    return legacy, xml


# ---------------------------------------------------------------- mutations


def _cut(data: bytes, rng) -> bytes:
    return data[: int(rng.integers(0, len(data)))]


def _flip(data: bytes, rng) -> bytes:
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 9))):
        b[int(rng.integers(0, len(b)))] ^= 1 << int(rng.integers(0, 8))
    return bytes(b)


def _overwrite(data: bytes, rng) -> bytes:
    at, n = int(rng.integers(0, len(data))), int(rng.integers(1, 65))
    return data[:at] + rng.integers(0, 256, n, dtype=np.uint8).tobytes() + data[at + n:]


def _insert(data: bytes, rng) -> bytes:
    at = int(rng.integers(0, len(data)))
    return data[:at] + rng.integers(0, 256, int(rng.integers(1, 65)), dtype=np.uint8).tobytes() + data[at:]


def _duplicate(data: bytes, rng) -> bytes:
    at = int(rng.integers(0, len(data)))
    n = int(rng.integers(1, max(2, len(data) // 20)))
    return data[:at] + data[at:at + n] + data[at:]


def _zero(data: bytes, rng) -> bytes:
    at, n = int(rng.integers(0, len(data))), int(rng.integers(1, 4097))
    return data[:at] + bytes(min(n, len(data) - at)) + data[at + n:]


HOSTILE_NUMBERS = (b"99999999999", b"4294967295", b"-1", b"0", b"-2147483648", b"1e308", b"nan")


def _numbers(data: bytes, rng) -> bytes:
    """Replace one number in the first 4 KiB (headers, counts) by a hostile one."""
    found = list(re.finditer(rb"-?\d+", data[:4096]))
    if not found:
        return _flip(data, rng)
    m = found[int(rng.integers(0, len(found)))]
    return data[:m.start()] + HOSTILE_NUMBERS[int(rng.integers(0, len(HOSTILE_NUMBERS)))] + data[m.end():]


BYTE_MUTATIONS = {"cut": _cut, "flip": _flip, "overwrite": _overwrite, "insert": _insert, "duplicate": _duplicate,
                  "zero": _zero, "numbers": _numbers}


def _zip_members(data: bytes) -> list:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return [(i.filename, zf.read(i.filename)) for i in zf.infolist()]


def _zip_bytes(members, compression=zipfile.ZIP_DEFLATED) -> bytes:
    import warnings

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with zipfile.ZipFile(buf, "w", compression) as zf:
            for name, blob in members:
                zf.writestr(name, blob)
    return buf.getvalue()


def _patch_headers(data: bytes, rng) -> bytes:
    """A field of every central-directory entry: flags, method, sizes, name length."""
    b = bytearray(data)
    offset, fmt, values = [(8, "<H", (1, 0x41, 0xFFFF)), (10, "<H", (99, 12, 14, 0xFFFF)),
                           (20, "<I", (0, 1, 0xFFFFFFFF)), (24, "<I", (0x7FFFFFF0, 0, 0xFFFFFFFF)),
                           (28, "<H", (0, 0xFFFF))][int(rng.integers(0, 5))]
    value = values[int(rng.integers(0, len(values)))]
    at = b.find(b"PK\x01\x02")
    while at >= 0:
        struct.pack_into(fmt, b, at + offset, value)
        at = b.find(b"PK\x01\x02", at + 4)
    return bytes(b)


def _hostile_json(rng):
    pick = int(rng.integers(0, 9))
    return [lambda: "[" * 50_000 + "]" * 50_000, lambda: [1, 2, 3], lambda: "x" * 2_000_000,
            lambda: "\ud800", lambda: float("nan"), lambda: 10 ** 400, lambda: {"a": None}, lambda: -1,
            lambda: 1e308][pick]()


def _manifest_edit(data: bytes, rng) -> bytes:
    """Set one manifest value (anywhere, at any depth) to a hostile one and write a valid digest, as a forger
    would; or duplicate the manifest; or make it a JSON list."""
    from workbench.core.io.headfile import with_integrity

    members = _zip_members(data)
    manifest = json.loads(dict(members)["manifest.json"])
    rest = [(n, b) for n, b in members if n != "manifest.json"]
    kind = int(rng.integers(0, 10))
    if kind == 0:
        return _zip_bytes([("manifest.json", json.dumps(manifest))] + rest + [("manifest.json", b"{}")])
    if kind == 1:
        return _zip_bytes([("manifest.json", b'["headshop-head", 1]')] + rest)
    node, parent, key = manifest, None, None
    for _ in range(int(rng.integers(1, 6))):             # down a random path, to a random depth
        keys = list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
        if not keys:
            break
        parent, key = node, keys[int(rng.integers(0, len(keys)))]
        if not isinstance(node[key], (dict, list)) or not node[key]:
            break
        node = node[key]
    value = _hostile_json(rng)
    if isinstance(value, str) and value.startswith("[["):
        text = json.dumps(manifest).replace('"version": 1', '"version": 1, "x": ' + value, 1)
        return _zip_bytes([("manifest.json", text)] + rest)
    if parent is not None:
        parent[key] = value
    try:
        manifest = with_integrity(manifest, dict(rest))
        text = json.dumps(manifest, allow_nan=True)
    except (ValueError, TypeError):
        text = json.dumps(manifest, allow_nan=True, default=str)
    return _zip_bytes([("manifest.json", text.encode("utf-8", "surrogatepass"))] + rest)


def _bomb(data: bytes, rng) -> bytes:
    members = _zip_members(data)
    name = members[int(rng.integers(1, len(members)))][0]
    return _zip_bytes([(n, b if n != name else bytes(64 << 20)) for n, b in members])


ZIP_MUTATIONS = {"headers": _patch_headers, "manifest": _manifest_edit, "bomb": _bomb}


def variants(fmt: str, data: bytes, rng, n: int):
    """``n`` (mutation name, bytes) for a clean file of format ``fmt``."""
    names = list(BYTE_MUTATIONS) + (list(ZIP_MUTATIONS) * 2 if fmt in ("head", "hcase") else [])
    for _ in range(n):
        name = names[int(rng.integers(0, len(names)))]
        fn = BYTE_MUTATIONS.get(name) or ZIP_MUTATIONS[name]
        try:
            yield name, fn(data, rng)
        except (zipfile.BadZipFile, KeyError, ValueError, TypeError):
            yield "flip", _flip(data, rng)


# ---------------------------------------------------------------- one try


def open_any(path: Path, fmt: str):
    from workbench.core.io.headfile import load_head
    from workbench.core.io.meshio import read_mesh
    from workbench.document import open_case

    if fmt == "head":
        return load_head(path)
    if fmt == "hcase":
        return open_case(path)
    return read_mesh(path)[0]


def classify(path: Path, fmt: str, mutation: str) -> str:
    """Read ``path`` here (no isolation) and say how it went."""
    from workbench.core.errors import HeadFileError, MeshReadError

    error = HeadFileError if fmt in ("head", "hcase") else MeshReadError
    try:
        open_any(path, fmt)
    except error as exc:
        return "clean" if str(path) in str(exc) else "unnamed"
    except MemoryError:
        return "memory"
    except Exception:  # noqa: BLE001 - what the fuzzer counts
        return "crash"
    # OBJ has no counts: a cut at a line end reads as a smaller mesh (documented), so only other formats count.
    return "silent" if mutation == "cut" and fmt != "obj" else "read"


def try_one(path: Path, fmt: str, mutation: str, limit_s: float = TIME_LIMIT_S) -> tuple[str, str]:
    """(outcome, detail) of reading ``path`` in a forked child, ``limit_s`` to answer; its growth in resident
    memory over 1 GiB counts as ``memory`` (its address space is capped 2 GiB above where it started)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                                              # the child: read, report, leave at once
        os.close(r)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)                                   # VTK's error log would drown the table
        try:
            pages = int(Path("/proc/self/statm").read_text().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            resource.setrlimit(resource.RLIMIT_AS, (pages + 2 * MEMORY_LIMIT, pages + 2 * MEMORY_LIMIT))
            start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            outcome = classify(path, fmt, mutation)
            grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - start) * 1024
            if grown > MEMORY_LIMIT and outcome != "memory":
                outcome = f"memory {outcome} grew {grown >> 20} MiB"
        except BaseException as exc:  # noqa: BLE001 - whatever escapes is a crash
            outcome = f"crash {type(exc).__name__}"
        os.write(w, outcome.encode())
        os._exit(0)
    os.close(w)
    ready, _, _ = select.select([r], [], [], limit_s)
    if not ready:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(r)
        return "hang", f"no answer in {limit_s:g} s"
    text = os.read(r, 200).decode()
    os.close(r)
    _, status = os.waitpid(pid, 0)
    if not text:
        return "crash", f"the child died (wait status {status})"
    return text.split()[0], text


# ---------------------------------------------------------------- the run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-format", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--formats", default=",".join(FILE_FORMATS))
    args = ap.parse_args(argv)
    os.environ.setdefault("HEADSHOP_CONFIG_DIR", tempfile.mkdtemp(prefix="headshop-fuzz-config-"))
    outcomes = ("clean", "unnamed", "crash", "hang", "memory", "silent", "read")
    print(f"# fuzz_inputs: {platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPUs, "
          f"seed {args.seed}, {args.per_format} variants per format, limits 1 GiB / {TIME_LIMIT_S:g} s")
    with tempfile.TemporaryDirectory(prefix="headshop-fuzz-") as tmp:
        folder = Path(tmp)
        files = clean_files(folder)
        print(f"{'format':10} {'tried':>6} " + " ".join(f"{o:>7}" for o in outcomes) + "   seconds")
        total = dict.fromkeys(outcomes, 0)
        bad_examples = []
        for fmt in args.formats.split(","):
            rng = np.random.default_rng([args.seed, FILE_FORMATS.index(fmt)])
            counts = dict.fromkeys(outcomes, 0)
            t0 = time.perf_counter()
            data = files[fmt].read_bytes()
            for k, (mutation, blob) in enumerate(variants(fmt, data, rng, args.per_format)):
                path = folder / f"v{k}.{fmt}"
                path.write_bytes(blob)
                outcome, detail = try_one(path, fmt, mutation)
                outcome = outcome if outcome in counts else "crash"
                counts[outcome] += 1
                if outcome not in ("clean", "read") and len(bad_examples) < 30:
                    bad_examples.append(f"{fmt} {mutation}: {outcome} {detail[:160]}")
                path.unlink()
            for o in outcomes:
                total[o] += counts[o]
            print(f"{fmt:10} {args.per_format:6d} " + " ".join(f"{counts[o]:7d}" for o in outcomes)
                  + f"   {time.perf_counter() - t0:7.1f}")
        print(f"{'all':10} {sum(total.values()):6d} " + " ".join(f"{total[o]:7d}" for o in outcomes))
        for line in bad_examples:
            print("  " + line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
