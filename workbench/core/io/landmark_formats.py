"""Head Shop's own landmark formats: CSV, 3D Slicer markups (.mrk.json, .fcsv), MeshLab picked points (.pp),
and ``LandmarkFile``, what every landmark reader returns (see workbench.core.io.landmark_io for reading and
writing any registered format). ``register_readers`` / ``register_writers`` add them to the registry
(workbench.core.io.registry), which calls them before any plugin.
"""
from __future__ import annotations

import csv
import difflib
import io
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.core.errors import LandmarkError
from workbench.core.model.landmarks import LAYERS, catalogue

SLICER_SCHEMA = ("https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/"
                 "Schema/markups-schema-v1.0.3.json#")
FCSV_COLUMNS = ("id", "x", "y", "z", "ow", "ox", "oy", "oz", "vis", "sel", "lock", "label", "desc",
                "associatedNodeID")


@dataclass
class LandmarkFile:
    """Landmarks as read from (or to be written to) a file."""

    names: list[str]
    positions: np.ndarray
    layers: list[str] | None = None     # None: every landmark on the skin; a list after __post_init__
    status: list[str] | None = None
    unknown: list[str] = field(default_factory=list)
    coordinate_system: str | None = None
    source: str = ""

    def __post_init__(self):
        self.names = [str(n) for n in self.names]
        self.positions = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        if self.layers is None:
            self.layers = ["skin"] * len(self.names)
        self.layers = [str(x) for x in self.layers]

    @property
    def layer_list(self) -> list[str]:
        """``layers`` as __post_init__ leaves it: one layer name per landmark."""
        assert self.layers is not None
        return self.layers

    def __len__(self) -> int:
        return len(self.names)

    def layer(self, layer: str) -> tuple[list[str], np.ndarray]:
        """Names and positions on one layer, in file order."""
        keep = [i for i, lay in enumerate(self.layer_list) if lay == layer]
        return [self.names[i] for i in keep], self.positions[keep]

    def as_dict(self, layer: str = "skin") -> dict[str, np.ndarray]:
        names, pos = self.layer(layer)
        return dict(zip(names, pos))

    def unknown_message(self) -> str:
        """A sentence for the user about the unknown names ('' when there are none)."""
        if not self.unknown:
            return ""
        cat = catalogue()
        hints = [f"{n} is a {cat.layer(n)} landmark (give its layer)" for n in self.unknown if n in cat]
        hints += [f"{n}: did you mean {close[0]}" for n in self.unknown if n not in cat
                  for close in [difflib.get_close_matches(n, cat.names, n=1, cutoff=0.6)] if close]
        return (f"{len(self.unknown)} landmark name(s) in {self.source or 'the file'} are not in the catalogue for "
                f"their layer and are not used: {', '.join(self.unknown[:20])}"
                + (f"; {'; '.join(hints[:5])}" if hints else "") + ".")


def check(lm: LandmarkFile, where: str) -> LandmarkFile:
    """Refuse NaN and duplicates, fill in ``unknown``; returns the same object."""
    n = len(lm.names)
    layers = lm.layer_list
    if lm.positions.shape != (n, 3) or len(layers) != n or (lm.status is not None and len(lm.status) != n):
        raise LandmarkError(f"{where}: {n} names but {len(lm.positions)} positions / {len(layers)} layers.")
    bad_layer = sorted({x for x in layers if x not in LAYERS})
    if bad_layer:
        raise LandmarkError(f"{where}: unknown layer(s) {', '.join(bad_layer)}; use skin or skull.")
    empty = [i + 1 for i, name in enumerate(lm.names) if not name.strip()]
    if empty:
        raise LandmarkError(f"{where}: landmark(s) number {', '.join(map(str, empty[:10]))} have no name; "
                            "name every landmark (see resources/landmarks/README.md).")
    nan = [lm.names[i] for i in np.flatnonzero(~np.isfinite(lm.positions).all(axis=1))]
    if nan:
        raise LandmarkError(f"{where}: landmark(s) {', '.join(nan[:10])} have missing, NaN or infinite "
                            "coordinates; place them or remove them from the file.")
    seen: dict[tuple[str, str], int] = {}
    dup = []
    for key in zip(layers, lm.names):
        seen[key] = seen.get(key, 0) + 1
        if seen[key] == 2:
            dup.append(f"{key[1]} ({key[0]})")
    if dup:
        raise LandmarkError(f"{where}: duplicate landmark name(s) {', '.join(dup[:10])}; keep one of each.")
    cat = catalogue()
    lm.unknown = [name for name, lay in zip(lm.names, layers) if name not in cat.names_of(lay)]
    lm.source = lm.source or where
    return lm


def _infer_layers(names) -> list[str]:
    """For formats without layers: a skull catalogue name is skull, everything else skin."""
    skull = set(catalogue().skull_names)
    return ["skull" if n in skull else "skin" for n in names]


def _number(value, what: str, where: str) -> float:
    try:
        return float(value) if str(value).strip() != "" else float("nan")
    except (TypeError, ValueError):
        raise LandmarkError(f"{where}: {what} is {value!r}, not a number.") from None


# ---------------------------------------------------------------- CSV


def read_csv(path) -> LandmarkFile:
    """A header row with at least name,x,y,z; optional layer (skin when absent) and status columns."""
    text = Path(path).read_text(encoding="utf-8-sig")
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise LandmarkError(f"{path} is empty; a landmark CSV needs a header row name,x,y,z and one row each.")
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in ("name", "x", "y", "z") if c not in header]
    if missing:
        raise LandmarkError(f"{path}: the header lacks column(s) {', '.join(missing)} (found "
                            f"{', '.join(header)}); a landmark CSV needs at least name,x,y,z.")
    col = {h: i for i, h in enumerate(header)}
    body = rows[1:]
    short = [k + 2 for k, r in enumerate(body) if len(r) < len(header)]
    if short:
        raise LandmarkError(f"{path}: row(s) {', '.join(map(str, short[:10]))} have fewer fields than the header.")
    names = [r[col["name"]].strip() for r in body]
    pos = np.array([[_number(r[col[a]], f"{a} of {r[col['name']]!r}", str(path)) for a in "xyz"] for r in body])
    layers = [r[col["layer"]].strip().lower() or "skin" for r in body] if "layer" in col else None
    status = [r[col["status"]].strip() for r in body] if "status" in col else None
    return LandmarkFile(names, pos.reshape(-1, 3), layers, status)


def write_csv(lm: LandmarkFile, path) -> None:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["name", "layer", "x", "y", "z"] + (["status"] if lm.status is not None else []))
    for i, name in enumerate(lm.names):
        row = [name, lm.layer_list[i]] + [repr(float(v)) for v in lm.positions[i]]
        writer.writerow(row + ([lm.status[i]] if lm.status is not None else []))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(buf.getvalue())


# ---------------------------------------------------------------- 3D Slicer .mrk.json


# The standard frame (x subject's left, y up, z forward) is not one of Slicer's: its files get LPS (x left,
# y posterior, z superior) with the axes converted, and a description that lets Head Shop convert them back.
STANDARD = "headshop-standard"
STANDARD_NOTE = "Head Shop standard frame, written as LPS (L = x, P = -z, S = y)"
_STD_TO_LPS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def standard_to_lps(points: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=float) @ _STD_TO_LPS.T


def lps_to_standard(points: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=float) @ _STD_TO_LPS


def _for_slicer(lm: LandmarkFile) -> tuple[np.ndarray, str, str]:
    """(positions, Slicer coordinate system, description) to write ``lm`` in."""
    if lm.coordinate_system == STANDARD:
        return standard_to_lps(lm.positions), "LPS", STANDARD_NOTE
    return np.asarray(lm.positions, dtype=float), lm.coordinate_system or "LPS", ""


def read_mrk_json(path) -> LandmarkFile:
    """Slicer markups JSON: every markup's controlPoints (label, position, positionStatus, description)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise LandmarkError(f"{path} is not valid JSON ({exc.msg}, line {exc.lineno}).") from None
    markups = doc.get("markups") if isinstance(doc, dict) else None
    if not isinstance(markups, list):
        raise LandmarkError(f"{path} has no 'markups' list; it is not a 3D Slicer markups file.")
    names, pos, layers, status, systems = [], [], [], [], set()
    for markup in markups:
        systems.add(markup.get("coordinateSystem", "LPS"))
        # A markup named skin/skull gives its points' layer; else the point's description or the catalogue.
        node_layer = str(markup.get("name", "")).lower()
        for k, cp in enumerate(markup.get("controlPoints", [])):
            label = str(cp.get("label", ""))
            p = cp.get("position") or []
            if len(p) != 3:
                raise LandmarkError(f"{path}: control point {label or k + 1!r} has no position (status "
                                    f"{cp.get('positionStatus', '?')}); place it in Slicer or delete it.")
            names.append(label)
            pos.append([_number(v, f"a coordinate of {label!r}", str(path)) for v in p])
            desc = str(cp.get("description", "")).lower()
            layers.append(desc if desc in LAYERS else node_layer if node_layer in LAYERS else None)
            status.append(str(cp.get("positionStatus", "defined")))
    inferred = _infer_layers(names)
    filled = [lay or inf for lay, inf in zip(layers, inferred)]
    system = "/".join(sorted(systems)) if systems else None
    points = np.array(pos).reshape(-1, 3)
    if system == "LPS" and all(str(m.get("description", "")) == STANDARD_NOTE for m in markups):
        points, system = lps_to_standard(points), STANDARD          # one of our standard-frame exports
    return LandmarkFile(names, points, filled, status, coordinate_system=system)


def write_mrk_json(lm: LandmarkFile, path) -> None:
    """One Slicer 'Fiducial' markup in file order; each point's description carries its layer."""
    positions, system, note = _for_slicer(lm)
    points = [{
        "id": str(i + 1), "label": name, "description": lm.layer_list[i], "associatedNodeID": "",
        "position": [float(v) for v in positions[i]],
        "orientation": [-1.0, -0.0, -0.0, -0.0, -1.0, -0.0, 0.0, 0.0, 1.0],
        "selected": True, "locked": False, "visibility": True,
        "positionStatus": (lm.status[i] if lm.status and lm.status[i] in ("defined", "preview", "undefined")
                           else "defined"),
    } for i, name in enumerate(lm.names)]
    markup = {"type": "Fiducial", "coordinateSystem": system, "coordinateUnits": "mm", "description": note,
              "locked": False, "fixedNumberOfControlPoints": False, "labelFormat": "%N-%d",
              "lastUsedControlPointNumber": len(points), "name": "headshop landmarks",
              "controlPoints": points, "measurements": []}
    with open(path, "w", encoding="utf-8") as fh:
        json.dump({"@schema": SLICER_SCHEMA, "markups": [markup]}, fh, indent=2)


# ---------------------------------------------------------------- 3D Slicer .fcsv


def read_fcsv(path) -> LandmarkFile:
    """Slicer fiducial CSV: '#' header lines (version, CoordinateSystem, columns), then one row per point."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    columns, system = list(FCSV_COLUMNS), None
    for line in lines:
        if line.startswith("#") and "=" in line:
            key, value = (s.strip() for s in line[1:].split("=", 1))
            if key.lower() == "columns":
                columns = [c.strip() for c in value.split(",")]
            elif key.lower() == "coordinatesystem":
                # Slicer 4.x wrote 0 for RAS, 1 for LPS.
                system = {"0": "RAS", "1": "LPS"}.get(value, value)
    body = [r for r in csv.reader(line for line in lines if line.strip() and not line.startswith("#"))]
    col = {c: i for i, c in enumerate(columns)}
    if not {"x", "y", "z", "label"} <= set(col):
        raise LandmarkError(f"{path}: the columns header lacks x, y, z or label; it is not a Slicer .fcsv file.")
    short = [k + 1 for k, r in enumerate(body) if len(r) <= max(col["x"], col["y"], col["z"], col["label"])]
    if short:
        raise LandmarkError(f"{path}: data row(s) {', '.join(map(str, short[:10]))} are truncated.")
    names = [r[col["label"]].strip() for r in body]
    pos = np.array([[_number(r[col[a]], f"{a} of {r[col['label']]!r}", str(path)) for a in "xyz"] for r in body])
    desc = [r[col["desc"]].strip().lower() if "desc" in col and len(r) > col["desc"] else "" for r in body]
    layers = [d if d in LAYERS else inf for d, inf in zip(desc, _infer_layers(names))]
    if (system or "LPS") == "LPS" and any(line.strip() == f"# {STANDARD_NOTE}" for line in lines):
        return LandmarkFile(names, lps_to_standard(pos.reshape(-1, 3)), layers, None, coordinate_system=STANDARD)
    return LandmarkFile(names, pos.reshape(-1, 3), layers, None, coordinate_system=system or "LPS")


def write_fcsv(lm: LandmarkFile, path) -> None:
    buf = io.StringIO()
    buf.write("# Markups fiducial file version = 4.11\n")
    positions, system, note = _for_slicer(lm)
    buf.write(f"# CoordinateSystem = {system}\n")
    if note:
        buf.write(f"# {note}\n")
    buf.write("# columns = " + ",".join(FCSV_COLUMNS) + "\n")
    writer = csv.writer(buf, lineterminator="\n")
    for i, name in enumerate(lm.names):
        x, y, z = (repr(float(v)) for v in positions[i])
        writer.writerow([f"vtkMRMLMarkupsFiducialNode_{i}", x, y, z, 0, 0, 0, 1, 1, 1, 0, name, lm.layer_list[i], ""])
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(buf.getvalue())


# ---------------------------------------------------------------- MeshLab .pp


def read_pp(path) -> LandmarkFile:
    """MeshLab PickedPoints XML: <point x y z name active/>; inactive points keep status 'inactive'."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise LandmarkError(f"{path} is not valid XML ({exc}); it is not a MeshLab .pp file.") from None
    if root.tag != "PickedPoints":
        raise LandmarkError(f"{path}: the root element is <{root.tag}>, not <PickedPoints>.")
    points = root.findall("point")
    names = [p.get("name", "") for p in points]
    pos = np.array([[_number(p.get(a), f"{a} of {p.get('name')!r}", str(path)) for a in "xyz"] for p in points])
    status = ["active" if p.get("active", "1") != "0" else "inactive" for p in points]
    layers = [p.get("layer", "") if p.get("layer") in LAYERS else inf for p, inf in zip(points, _infer_layers(names))]
    return LandmarkFile(names, pos.reshape(-1, 3), layers, status)


def write_pp(lm: LandmarkFile, path, mesh_name: str = "") -> None:
    root = ET.Element("PickedPoints")
    data = ET.SubElement(root, "DocumentData")
    ET.SubElement(data, "DataFileName", name=mesh_name)
    ET.SubElement(data, "templateName", name="headshop")
    for i, name in enumerate(lm.names):
        x, y, z = (repr(float(v)) for v in lm.positions[i])
        active = "0" if lm.status and lm.status[i] == "inactive" else "1"
        # 'layer' is our own attribute; MeshLab ignores it, our reader also infers it from the catalogue.
        ET.SubElement(root, "point", x=x, y=y, z=z, active=active, name=name, layer=lm.layer_list[i])
    ET.indent(root)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("<!DOCTYPE PickedPoints>\n" + ET.tostring(root, encoding="unicode") + "\n")


# ---------------------------------------------------------------- registration (called by the registry)


def register_readers(registry) -> None:
    registry.add_landmark_reader("csv", (".csv",), read_csv, "CSV with name,x,y,z[,layer][,status]")
    registry.add_landmark_reader("mrk.json", (".mrk.json", ".json"), read_mrk_json, "3D Slicer markups JSON")
    registry.add_landmark_reader("fcsv", (".fcsv",), read_fcsv, "3D Slicer fiducial CSV")
    registry.add_landmark_reader("pp", (".pp",), read_pp, "MeshLab picked points")


def register_writers(registry) -> None:
    registry.add_landmark_writer("csv", (".csv",), write_csv, "CSV name,layer,x,y,z[,status]")
    registry.add_landmark_writer("mrk.json", (".mrk.json", ".json"), write_mrk_json, "3D Slicer markups JSON")
    registry.add_landmark_writer("fcsv", (".fcsv",), write_fcsv, "3D Slicer fiducial CSV")
    registry.add_landmark_writer("pp", (".pp",), write_pp, "MeshLab picked points")
