"""Re-run a case's logged operations from their inputs and say whether the results are identical.

Each replayable entry (fit, age, simulate, surgery) is run again with its logged parameters; its input head is the
replayed output of an earlier entry when there is one (so the chain is recomputed from the scan), else a head
the case stores, else the bundled reference. Identical means the same geometry hash; otherwise the report
gives the largest vertex distance (mm) to the stored result.

The logged hashes alone prove nothing about what the case stores (an edited head with its array checksum updated
kept its logged hash), so each result is compared with the head the case stores in its role (``fitted``,
``aged/<age>``), including its skin fields (the fit's distance map, the aging's spread) and landmark status, and
the recomputed metrics with the stored ones (``fit_metrics``, ``aging_metrics``): every number the report prints.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from workbench.core.errors import Cancelled, HeadShopError
from workbench.core.model.head import PARTS
from workbench.document.audit import REPLAYABLE, head_sha256, jsonable, packages_of
from workbench.document.case import Case
from workbench.document.environment import package_versions, packages_digest, version_differences
from workbench.document.operations import Unavailable, execute

# Below this (mm) a result that is not bit-identical counts as reproduced: floating-point summation order
# (threads, BLAS) moves vertices by ~1e-12 mm, far below any anatomical meaning.
TOLERANCE_MM = 1e-6
# Metrics that measure the run, not the result (they differ from run to run).
VOLATILE_METRICS = ("seconds", "timings")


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
    problems: list = field(default_factory=list)      # stored heads no replayed entry accounts for, in words

    @property
    def identical(self) -> bool:
        """True when every replayable operation reproduced its logged result exactly (and there was one)."""
        return bool(self.operations) and not self.problems and all(o.status == "identical" for o in self.operations)

    @property
    def reproduced(self) -> int:
        """Operations identical or within TOLERANCE_MM of their logged result."""
        return sum(o.status in ("identical", "within tolerance") for o in self.operations)

    @property
    def all_reproduced(self) -> bool:
        return bool(self.operations) and not self.problems and self.reproduced == len(self.operations)

    def to_json(self) -> dict:
        return {"identical": self.identical, "reproduced": self.all_reproduced, "tolerance_mm": TOLERANCE_MM,
                "operations": [asdict(o) for o in self.operations], "problems": list(self.problems)}

    def summary(self) -> str:
        problems = [f"problem: {p}" for p in self.problems]
        if not self.operations:
            return "\n".join(problems + ["nothing to replay: the audit log has no fit, age, simulate or surgery "
                                          "operation."])
        lines = []
        for o in self.operations:
            note = f" [{o.message}]" if o.message and o.status in ("identical", "within tolerance", "differs") else ""
            lines.append(f"#{o.entry} {o.operation}: {_verdict(o)}{note}")
        n = len(self.operations)
        exact = sum(o.status == "identical" for o in self.operations)
        verdict = ("all identical" if self.identical else
                   f"all reproduced ({exact} of {n} bit-identical)" if self.all_reproduced else
                   f"{self.reproduced} of {n} reproduced")
        if self.problems:
            verdict += f"; {len(self.problems)} stored head(s) not accounted for by the log"
        return "\n".join(lines + problems + [f"replay: {verdict}"])


def _verdict(o: OperationReplay) -> str:
    if o.status == "identical":
        return "identical (SHA-256 matches)"
    if o.status == "within tolerance":
        return (f"reproduced within {TOLERANCE_MM:g} mm (max vertex distance {o.max_distance_mm:.3g} mm, "
                f"{o.worst_part}; not bit-identical)")
    if o.status == "differs" and o.max_distance_mm == 0.0:
        return "differs (the geometry is identical)"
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
    final = last_in_role(entries)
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
            head_in = pool.get(sha_in) or replayed.get(sha_in) or reference_with(case, sha_in)
            if head_in is None:
                item.message = "its input head is not stored in the case and is not the reference head"
                continue
        t0 = time.perf_counter()
        try:
            head_out, metrics = execute(entry.operation, head_in, entry.parameters, cancel=cancel)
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
        notes = [n for n in (_check_reference(case, entry) if entry.operation == "fit" else
                             _check_norms(entry) if entry.operation == "age" else "",
                             _check_packages(case, entry)) if n]
        replayed[logged] = head_out
        role = role_of(entry)
        stored, stored_metrics = (_stored_result(case, role) if final.get(role) is entry else (None, None))
        if stored is None:
            stored = pool.get(logged)
        problems = []
        if stored is not None:
            stored_sha = head_sha256(stored)
            if stored_sha != logged:
                problems.append(f"the stored {role} head (geometry {stored_sha[:12]}) is not the logged result "
                                f"({logged[:12] or 'no hash logged'})")
            if stored_sha == item.replayed_sha256:
                item.max_distance_mm = 0.0
            else:
                item.max_distance_mm, item.worst_part = max_vertex_distance(head_out, stored)
                if item.max_distance_mm is None or item.max_distance_mm > TOLERANCE_MM:
                    problems.append(f"the result differs from the stored {role} head")
            problems += field_differences(head_out, stored, role)
        elif item.replayed_sha256 != logged:
            problems.append(f"the result's geometry hash {item.replayed_sha256[:12]} is not the logged "
                            f"{logged[:12] or '(none)'}")
        if stored_metrics is not None:
            problems += metric_differences(stored_metrics, metrics, f"{_metrics_name(entry)}")
        if problems:
            item.status = "differs"
            notes = problems + notes
        elif item.replayed_sha256 == logged:
            item.status, item.max_distance_mm = "identical", 0.0
        else:
            item.status = "within tolerance"
        item.message = "; ".join(notes)
    report.problems = stored_vs_log(case, skip_roles=set(final))
    if progress:
        progress(1.0, "replay done")
    return report


def role_of(entry) -> str:
    """Where a replayable entry's result is kept in the case: ``fitted``, ``aged/<age>`` or ``current`` (simulate,
    surgery: the operated head becomes the current head; it is checked against the case's heads by its hash, and
    its skin fields, the surgery's change map among them, against the stored head's)."""
    if entry.operation == "fit":
        return "fitted"
    if entry.operation == "age":
        try:
            return f"aged/{float(entry.parameters.get('to_age')):g}"
        except (TypeError, ValueError):
            return "aged/?"
    return "current"


def last_in_role(entries) -> dict:
    """role -> the last entry in force that put its result there (the one whose result the case must hold)."""
    return {role_of(e): e for e in entries if e.operation in ("fit", "age")}


def _stored_result(case: Case, role: str):
    if role == "fitted":
        return case.fitted, case.fit_metrics if case.fitted is not None else None
    if role.startswith("aged/"):
        try:
            age = float(role.split("/", 1)[1])
        except ValueError:
            return None, None
        head = case.aged.get(age)
        return head, case.aging_metrics.get(age, {}) if head is not None else None
    return None, None


def _metrics_name(entry) -> str:
    return "fit_metrics" if entry.operation == "fit" else f"aging_metrics[{role_of(entry)[5:]}]"


def field_differences(replayed, stored, role: str) -> list[str]:
    """What the stored head carries besides geometry and the report prints: skin fields, landmark status."""
    out = []
    a, b = replayed.skin_fields, stored.skin_fields
    if sorted(a) != sorted(b):
        out.append(f"the stored {role} head has skin fields {sorted(b)}, the result {sorted(a)}")
    for key in sorted(set(a) & set(b)):
        x, y = np.asarray(a[key], dtype=float), np.asarray(b[key], dtype=float)
        if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            out.append(f"skin field {key} of the stored {role} head differs in shape or missing values")
            continue
        ok = ~np.isnan(x)
        diff = float(np.abs(x[ok] - y[ok]).max()) if ok.any() else 0.0
        if not diff <= TOLERANCE_MM:
            out.append(f"skin field {key} of the stored {role} head differs by up to {diff:.4g}")
    if dict(replayed.landmark_status) != dict(stored.landmark_status):
        out.append(f"the landmark status of the stored {role} head differs from the result's")
    return out


def metric_differences(stored, replayed, name: str, limit: int = 6) -> list[str]:
    """Every stored metric compared with the recomputed one (numbers to TOLERANCE_MM, relative 1e-9)."""
    fresh = json.loads(json.dumps(jsonable(replayed)))
    out: list[str] = []
    _compare(json.loads(json.dumps(jsonable(stored))), fresh, name, out)
    return out[:limit] + ([f"and {len(out) - limit} more metric differences"] if len(out) > limit else [])


def _compare(a, b, at: str, out: list) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k in VOLATILE_METRICS:
                continue
            if k not in a or k not in b:
                out.append(f"{at}.{k}: {'missing in the case' if k not in a else 'not produced by the replay'}")
            else:
                _compare(a[k], b[k], f"{at}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{at}: {len(a)} stored items, {len(b)} recomputed")
        else:
            for i, (x, y) in enumerate(zip(a, b)):
                _compare(x, y, f"{at}[{i}]", out)
    elif _number(a) and _number(b):
        if not (a == b or (math.isnan(a) and math.isnan(b))
                or abs(a - b) <= TOLERANCE_MM + 1e-9 * max(abs(a), abs(b))):
            out.append(f"{at}: stored {a:.6g}, recomputed {b:.6g}")
    elif a != b:
        out.append(f"{at}: stored {str(a)[:40]!r}, recomputed {str(b)[:40]!r}")


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def stored_vs_log(case: Case, skip_roles=()) -> list[str]:
    """Static check, nothing re-run: each stored head must be what the audit log says produced it.

    A fitted or aged head must carry the geometry hash the last fit/age in force logged as its output; a head with
    no such entry (a head file's) must at least appear in the log. Returns the problems in words.
    """
    effective = case.audit.effective()
    final = last_in_role([e for e in effective if e.operation in REPLAYABLE])
    seen = {h for e in effective for h in (*e.inputs.values(), *e.outputs.values())}
    out = []
    for role, head in case.heads().items():
        if role in skip_roles:
            continue
        sha = head_sha256(head)
        entry = final.get(role)
        if entry is not None:
            logged = entry.outputs.get("head", "")
            if sha != logged:
                out.append(f"the stored {role} head (geometry {sha[:12]}) is not the logged result of #{entry.id} "
                           f"{entry.operation} ({logged[:12] or 'no hash logged'})")
        elif sha not in seen:
            out.append(f"the stored {role} head (geometry {sha[:12]}) appears nowhere in the audit log")
    return out


def reference_with(case: Case, sha: str):
    """The bundled reference head (the case's, female or male) whose geometry hash is ``sha``, or None."""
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


def _check_packages(case: Case, entry) -> str:
    """A note when the packages replaying a step differ from those that made it (the case keeps their versions)."""
    made_with = packages_of(entry.software)
    if not made_with or made_with == packages_digest():
        return ""
    recorded = case.package_sets.get(made_with)
    if recorded is None:
        return f"it was made with other package versions (digest {made_with}; the case does not list them)"
    diff = version_differences(recorded, package_versions())
    return "it was made with other package versions: " + ", ".join(diff[:12]) + (" ..." if len(diff) > 12 else "")
