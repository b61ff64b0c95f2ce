"""The landmark catalogue (resources/landmarks/catalogue.csv): the 60 skin and 22 skull landmarks of the method.

The CSV is the only list of names in the project; this module loads it, checks it and answers questions about it.
"""
from __future__ import annotations

import csv
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from workbench.core.errors import LandmarkError

N_SKIN, N_SKULL = 60, 22
COLUMNS = ("name", "layer", "code", "full_name", "definition", "side", "mirror", "pair", "mesh", "farkas_ref")
SIDES = ("midline", "right", "left")
MESHES = ("skin", "skull", "mandible")
LAYERS = ("skin", "skull")


@dataclass(frozen=True)
class LandmarkEntry:
    """One catalogue row. ``pair``: the partner on the other layer ('' when none); ``mirror``: itself on the midline."""

    name: str
    layer: str
    code: str
    full_name: str
    definition: str
    side: str
    mirror: str
    pair: str
    mesh: str
    region: str
    farkas_ref: str

    @property
    def bilateral(self) -> bool:
        return self.side != "midline"


class Catalogue:
    """The checked catalogue: names in file order per layer, entries, mirrors and skull → skin pairs."""

    def __init__(self, entries: list[LandmarkEntry], source: str = "catalogue"):
        self.source = source
        self._entries = {e.name: e for e in entries}
        self.entries = tuple(entries)
        self.skin_names = tuple(e.name for e in entries if e.layer == "skin")
        self.skull_names = tuple(e.name for e in entries if e.layer == "skull")
        # Skull landmark → skin landmark, in catalogue order (rhinion has no skin partner).
        self.pairs = {e.name: e.pair for e in entries if e.layer == "skull" and e.pair}
        _validate(self)

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return self.skin_names + self.skull_names

    def entry(self, name: str) -> LandmarkEntry:
        try:
            return self._entries[name]
        except KeyError:
            raise LandmarkError(f"unknown landmark {name!r}: it is not in the catalogue ({self.source}); "
                                f"see resources/landmarks/README.md for the {len(self)} names.") from None

    def names_of(self, layer: str) -> tuple[str, ...]:
        if layer not in LAYERS:
            raise LandmarkError(f"unknown landmark layer {layer!r}; use one of {', '.join(LAYERS)}.")
        return self.skin_names if layer == "skin" else self.skull_names

    def mirror(self, name: str) -> str:
        """The bilateral partner (``ex_r`` → ``ex_l``); a midline landmark is its own mirror."""
        return self.entry(name).mirror

    def definition(self, name: str) -> str:
        return self.entry(name).definition

    def layer(self, name: str) -> str:
        return self.entry(name).layer

    def mesh(self, name: str) -> str:
        return self.entry(name).mesh

    def skin_pair(self, skull_name: str) -> str:
        """The skin landmark a skull landmark pairs with ('' when it has none)."""
        return self.entry(skull_name).pair

    def skull_pair(self, skin_name: str) -> str:
        return self.entry(skin_name).pair

    def mirror_map(self, names) -> list[int]:
        """For a list of names, the index of each name's mirror within the same list (raises if one is missing)."""
        index = {n: i for i, n in enumerate(names)}
        missing = [n for n in names if self.mirror(n) not in index]
        if missing:
            raise LandmarkError(f"the mirror partners of {', '.join(missing[:10])} are not in the list.")
        return [index[self.mirror(n)] for n in names]

    def unknown(self, names, layer: str | None = None) -> list[str]:
        """Names not in the catalogue (or not on ``layer``), in the order given."""
        valid = set(self.names_of(layer)) if layer else set(self._entries)
        return [n for n in names if n not in valid]


def _validate(cat: Catalogue) -> None:
    """Refuse a catalogue that breaks the method's contract: counts, sides, mirrors, pairs, meshes."""
    where = cat.source
    problems: list[str] = []
    if len(cat._entries) != len(cat.entries):
        dup = sorted(name for name, count in Counter(e.name for e in cat.entries).items() if count > 1)
        problems.append(f"duplicate names {', '.join(dup)}")
    if (len(cat.skin_names), len(cat.skull_names)) != (N_SKIN, N_SKULL):
        problems.append(f"{len(cat.skin_names)} skin and {len(cat.skull_names)} skull landmarks "
                        f"(the method needs {N_SKIN} and {N_SKULL})")
    for e in cat.entries:
        if e.layer not in LAYERS or e.side not in SIDES or e.mesh not in MESHES:
            problems.append(f"{e.name}: layer/side/mesh {e.layer}/{e.side}/{e.mesh} not one of "
                            f"{LAYERS}/{SIDES}/{MESHES}")
            continue
        if e.layer == "skin" and e.mesh != "skin" or e.layer == "skull" and e.mesh == "skin":
            problems.append(f"{e.name}: a {e.layer} landmark cannot sit on mesh {e.mesh}")
        suffix = {"midline": "", "right": "_r", "left": "_l"}[e.side]
        if suffix and not e.name.endswith(suffix) or not suffix and e.name.endswith(("_r", "_l")):
            problems.append(f"{e.name}: name does not match side {e.side}")
        m = cat._entries.get(e.mirror)
        if m is None or m.mirror != e.name or (m.name == e.name) != (e.side == "midline") or m.layer != e.layer:
            problems.append(f"{e.name}: mirror {e.mirror!r} is missing or inconsistent")
        if e.pair:
            p = cat._entries.get(e.pair)
            if p is None or p.layer == e.layer or p.pair != e.name:
                problems.append(f"{e.name}: pair {e.pair!r} is missing, on the same layer or not paired back")
        if not e.definition.strip():
            problems.append(f"{e.name}: empty definition")
    if problems:
        raise LandmarkError(f"the landmark catalogue {where} is inconsistent: " + "; ".join(problems[:12])
                            + ("" if len(problems) <= 12 else f"; … {len(problems) - 12} more")
                            + ". Fix the CSV (see resources/landmarks/README.md).")


def read_catalogue(path) -> Catalogue:
    """Load and check a catalogue CSV (the bundled one, or a user's edited copy)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise LandmarkError(f"landmark catalogue {path} lacks columns {', '.join(missing)}.")
            rows = list(reader)
    except OSError as exc:
        raise LandmarkError(f"cannot read the landmark catalogue {path}: {exc.strerror}.") from exc
    entries = [LandmarkEntry(**{f: (r.get(f) or "").strip() for f in LandmarkEntry.__dataclass_fields__})
               for r in rows]
    return Catalogue(entries, source=str(path))


@lru_cache(maxsize=1)
def catalogue() -> Catalogue:
    """The bundled catalogue, loaded once."""
    from workbench.core.paths import resource_path

    return read_catalogue(resource_path("landmarks", "catalogue.csv"))


def skin_names() -> tuple[str, ...]:
    return catalogue().skin_names


def skull_names() -> tuple[str, ...]:
    return catalogue().skull_names
