"""Re-run a case's logged operations from their inputs and say whether the results are identical.

Each replayable entry (fit, age, simulate) is run again with its logged parameters; its input head is the
replayed output of an earlier entry when there is one (so the chain is recomputed from the scan), else a head
the case stores, else the bundled reference. Identical means the same geometry hash; otherwise the report
gives the largest vertex distance (mm) to the stored result.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from workbench.core.errors import Cancelled, HeadShopError
from workbench.core.model.head import PARTS
from workbench.document.audit import REPLAYABLE, head_sha256
from workbench.document.case import Case
from workbench.document.operations import Unavailable, execute

# Below this (mm) a result that is not bit-identical counts as reproduced: floating-point summation order
# (threads, BLAS) moves vertices by ~1e-12 mm, far below any anatomical meaning.
TOLERANCE_MM = 1e-6


@dataclass
class OperationReplay:
    entry: int
    operation: str
    status: str                        # identical | within tolerance | differs | skipped | failed
    message: str = ""
    logged_sha256: str = ""
    replayed_sha256: str = ""
    max_distance_mm: float | None = None
    worst_part: str = ""
    seconds: float = 0.0


@dataclass
class ReplayReport:
    operations: list = field(default_factory=list)

    @property
    def identical(self) -> bool:
        """True when every replayable operation reproduced its logged result exactly (and there was one)."""
        return bool(self.operations) and all(o.status == "identical" for o in self.operations)

    @property
    def reproduced(self) -> int:
        """Operations identical or within TOLERANCE_MM of their logged result."""
        return sum(o.status in ("identical", "within tolerance") for o in self.operations)

    @property
    def all_reproduced(self) -> bool:
        return bool(self.operations) and self.reproduced == len(self.operations)

    def to_json(self) -> dict:
        return {"identical": self.identical, "reproduced": self.all_reproduced, "tolerance_mm": TOLERANCE_MM,
                "operations": [asdict(o) for o in self.operations]}

    def summary(self) -> str:
        if not self.operations:
            return "nothing to replay: the audit log has no fit, age or simulate operation."
        lines = []
        for o in self.operations:
            note = f" [{o.message}]" if o.message and o.status in ("identical", "within tolerance", "differs") else ""
            lines.append(f"#{o.entry} {o.operation}: {_verdict(o)}{note}")
        n = len(self.operations)
        exact = sum(o.status == "identical" for o in self.operations)
        verdict = ("all identical" if self.identical else
                   f"all reproduced ({exact} of {n} bit-identical)" if self.all_reproduced else
                   f"{self.reproduced} of {n} reproduced")
        return "\n".join(lines + [f"replay: {verdict}"])


def _verdict(o: OperationReplay) -> str:
    if o.status == "identical":
        return "identical (SHA-256 matches)"
    if o.status == "within tolerance":
        return (f"reproduced within {TOLERANCE_MM:g} mm (max vertex distance {o.max_distance_mm:.3g} mm, "
                f"{o.worst_part}; not bit-identical)")
    if o.status == "differs":
        return "differs: max vertex distance " + (f"{o.max_distance_mm:.4g} mm ({o.worst_part})"
                                                  if o.max_distance_mm is not None
                                                  else "unknown (the logged result is not stored in the case)")
    return f"{o.status}: {o.message}"


def max_vertex_distance(a, b) -> tuple[float | None, str]:
    """Largest distance (mm) between corresponding vertices of two heads, and the part where it is."""
    worst, where = 0.0, ""
    for p in PARTS:
        va, vb = a.part(p).vertices, b.part(p).vertices
        if va.shape != vb.shape:
            return None, f"{p} has {len(va)} vs {len(vb)} vertices"
        if len(va):
            d = float(np.linalg.norm(va - vb, axis=1).max())
            if d > worst or not where:
                worst, where = d, p
    return worst, where


def replay(case: Case, progress=None, cancel=None) -> ReplayReport:
    import time

    pool = {head_sha256(h): h for h in case.heads().values()}
    replayed: dict[str, object] = {}
    entries = [e for e in case.audit.effective() if e.operation in REPLAYABLE]
    report = ReplayReport()
    for k, entry in enumerate(entries):
        if progress:
            progress(k / max(len(entries), 1), f"replaying #{entry.id} {entry.operation}")
        logged = entry.outputs.get("head", "")
        item = OperationReplay(entry.id, entry.operation, "skipped", logged_sha256=logged)
        report.operations.append(item)
        head_in = None
        if entry.operation != "fit":
            sha_in = entry.inputs.get("head", "")
            # The exact logged input when the case stores it (each step checked on its own), else the replay's.
            head_in = pool.get(sha_in) or replayed.get(sha_in) or _reference_with(case, sha_in)
            if head_in is None:
                item.message = "its input head is not stored in the case and is not the reference head"
                continue
        t0 = time.perf_counter()
        try:
            head_out, _ = execute(entry.operation, head_in, entry.parameters, cancel=cancel)
        except Cancelled:
            raise
        except Unavailable as exc:
            item.message = str(exc)
            continue
        except (HeadShopError, KeyError, TypeError, ValueError) as exc:   # damaged or incomplete log entry
            item.status, item.message = "failed", f"{type(exc).__name__}: {exc}"
            continue
        item.seconds = time.perf_counter() - t0
        item.replayed_sha256 = head_sha256(head_out)
        if entry.operation == "fit":
            item.message = _check_reference(case, entry)
        elif entry.operation == "age":
            item.message = _check_norms(entry)
        replayed[logged] = head_out
        if item.replayed_sha256 == logged:
            item.status, item.max_distance_mm = "identical", 0.0
            continue
        item.status = "differs"
        if logged in pool:
            item.max_distance_mm, item.worst_part = max_vertex_distance(head_out, pool[logged])
            if item.max_distance_mm is not None and item.max_distance_mm <= TOLERANCE_MM:
                item.status = "within tolerance"
    if progress:
        progress(1.0, "replay done")
    return report


def _reference_with(case: Case, sha: str):
    from workbench.core.reference.heads import load_head_or_reference

    for spec in dict.fromkeys((case.reference, "reference:f", "reference:m")):
        try:
            head = load_head_or_reference(spec)
        except HeadShopError:
            continue
        if head_sha256(head) == sha:
            return head
    return None


def _check_norms(entry) -> str:
    from workbench.document.operations import norm_tables_sha256

    want = entry.inputs.get("norm_tables")
    if not want:
        return ""
    try:
        have = norm_tables_sha256(entry.parameters.get("table", ""))
    except HeadShopError as exc:
        return f"norm tables unavailable ({exc})"
    return "" if have == want else "the norm tables differ from those logged (a table file changed)"


def _check_reference(case: Case, entry) -> str:
    from workbench.core.reference.heads import load_head_or_reference

    want = entry.inputs.get("reference")
    if not want:
        return ""
    try:
        have = head_sha256(load_head_or_reference(entry.parameters.get("reference", case.reference)))
    except HeadShopError as exc:
        return f"reference head unavailable ({exc})"
    return "" if have == want else "the bundled reference head differs from the one logged"
