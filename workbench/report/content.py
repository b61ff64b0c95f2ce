"""What a report says, gathered from a case without drawing anything: identification, inputs with SHA-256,
method and citations, landmark, measurement and fit tables, audit log, and what is missing."""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from workbench.core.anthropometry.measure import SKULL_CAUSE, extreme_z_warnings, scale_estimated, scale_note
from workbench.core.errors import HeadShopError
from workbench.document.audit import file_sha256, head_sha256, packages_of, software_version
from workbench.document.case import Case
from workbench.document.environment import package_versions, packages_digest, version_differences
from workbench.document.integrity import reported_digest
from workbench.document.replay import reference_with

KAHLER_2002 = ("Kähler K, Haber J, Yamauchi H, Seidel H-P (2002). Head shop: Generating animated head models "
               "with anatomical structure. Proceedings of the ACM SIGGRAPH/Eurographics Symposium on Computer "
               "Animation (SCA 2002), San Antonio, 55–63.")
FARKAS_1994 = "Farkas LG (ed.) (1994). Anthropometry of the Head and Face, 2nd ed. Raven Press, New York."

METHOD = [
    "The head is modelled as in Kähler et al. (2002): a reference head with anatomical structure (skin, skull, "
    "mandible, eyes, teeth, tongue and virtual facial muscles) is deformed as a whole by a smooth "
    "thin-plate-spline warp defined by pairs of corresponding landmarks (Farkas 1994 anthropometric points on "
    "the skin, craniometric points on the bone).",
    "Fitting to a scan: the examiner places a few landmarks on the scan; the others are predicted by warping "
    "the reference landmarks and are shown as predicted or, where the scan has no surface, as mid-air. The "
    "warp is then refined by subdividing the landmark triangulation (the feature mesh) and projecting the new "
    "points onto the scan, three times by default, so that the reference skin follows the scan closely while "
    "skull and muscles follow the skin at the paired landmarks.",
    "Age change: each anthropometric measurement of the head is placed in the distribution of its age and sex "
    "(z-score) in the selected norm tables and moved to the same position in the distribution of the target "
    "age, d_t = μ_t + (σ_t / σ_c)(d_c − μ_c). New landmark positions satisfying these distances are solved for, "
    "and the whole head is warped to them. This keeps the individual's deviations from the norm unchanged, "
    "which may preserve a face's character more strongly than real growth does; the uncertainty map shows how "
    "far plausible faces spread around the one shown.",
    "Every operation is recorded in the audit log below with its parameters and the SHA-256 of its inputs and "
    "outputs; `headshop replay CASE` re-runs the log and reports whether the results are identical.",
]

# Skin fields that hold an aged face's spread (mm): the first present is the uncertainty map.
UNCERTAINTY_FIELDS = ("age_spread_mm", "aging_spread", "uncertainty", "spread", "age_spread")


@dataclass
class Section:
    """A table of text cells with a title; ``missing`` explains why it is empty."""

    title: str
    header: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    missing: str = ""
    note: str = ""


@dataclass
class ReportContent:
    title: str
    identification: list                       # (label, value)
    inputs: Section
    method: list
    citations: list
    landmarks: Section
    head_landmarks: Section
    measurements: list                         # Section per age step (or one for the current head)
    fit: Section
    audit: Section
    missing: list                              # plain sentences: what the case does not have yet
    generated: str = ""
    surgery: list = field(default_factory=list)   # Sections of each surgery step in force (none: no surgery)


def _fmt(x, digits: int = 2) -> str:
    if x is None:
        return "—"
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            return "—"
        text = f"{x:.{digits}f}"
        return text[1:] if text.startswith("-") and float(text) == 0 else text   # no "-0.00"
    return str(x)


def identification(case: Case) -> list:
    i = case.info
    return [("Case number", i.case_number or "(not entered)"), ("Examiner", i.examiner or "(not entered)"),
            ("Date", i.date or "(not entered)"), ("Case file", str(case.path) if case.path else "(not saved)"),
            ("Sex", {"f": "female", "m": "male"}.get(case.sex, case.sex)),
            ("Current age", f"{case.age:g} years" if case.age is not None else "(not entered)"),
            ("Target ages", ", ".join(f"{a:g}" for a in case.target_ages) or "(none)"),
            ("Norm table", case.norm_table or "default bundled tables"), ("Software", software_version()),
            ("Scale", "ESTIMATED: the scan's unit was unknown; every size and z-score rests on the fit's size "
                      "estimate" if any(scale_estimated(h) for h in case.heads().values()) else "known"),
            ("Packages (this report)", ", ".join(f"{k} {v}" for k, v in package_versions().items())),
            ("Packages (the case's steps)", steps_packages(case)),
            ("Notes", i.notes or "(none)")]


def steps_packages(case: Case) -> str:
    """Whether the logged steps were made with this report's package versions, and which differ if not."""
    used = {packages_of(e.software) for e in case.audit if packages_of(e.software)}
    if not used:
        return "not recorded (a case from before package versions were logged)"
    if used == {packages_digest()}:
        return "the same as this report's"
    out = []
    for digest in sorted(used - {packages_digest()}):
        recorded = case.package_sets.get(digest)
        diff = version_differences(recorded, package_versions()) if recorded else ["versions not kept in the case"]
        out.append(f"steps made with package set {digest}: " + ", ".join(diff))
    return "; ".join(out)


def inputs_section(case: Case) -> Section:
    rows = [["scan", s.path, s.sha256] for s in case.scans]
    rows += [["input file", s.path, s.sha256] for s in case.sources]
    if case.path and Path(case.path).is_file():
        rows.append(["case file (as saved)", str(case.path), file_sha256(case.path)])
    rows += _resource_rows(case)
    for role, head in case.heads().items():
        rows.append([f"head: {role}", "geometry hash (see file-formats.md)", head_sha256(head)])
    return Section("Inputs and their SHA-256", ["role", "file", "SHA-256"], rows,
                   missing="" if rows else "no input files are recorded in this case.")


def _resource_rows(case: Case) -> list:
    """Every reference head and norm table the case's heads and logged steps used, read from the heads' own
    metadata (the reference each derives from, the tables of each aging in its history) and the audit log (the
    reference of each fit, the table of each aging step), each with its file and SHA-256."""
    rows: list = []
    users: dict[str, list] = {}
    for role, head in case.heads().items():
        name = str((head.metadata or {}).get("name", ""))
        if name:
            users.setdefault(name, []).append(role)
    for entry in case.audit.effective():
        if entry.operation == "fit" and entry.parameters.get("reference"):
            spec = str(entry.parameters["reference"])
            key = f"reference_{spec.split(':', 1)[1]}" if spec.startswith("reference:") else \
                "reference_f" if spec == "reference" else spec
            users.setdefault(key, []).append(f"fit #{entry.id}")
    for name, used_by in users.items():
        path = _bundled_reference(name)
        rows.append([f"reference head {name} (used by {', '.join(used_by)})",
                     str(path) if path else "not bundled with this Head Shop",
                     file_sha256(path) if path else "-"])
    for table, used_by in _norm_tables_used(case).items():
        origin = _table_origin(table)
        rows.append([f"norm table {table} (used by {', '.join(used_by)})", origin or "not found here",
                     file_sha256(origin) if origin and Path(origin).is_file() else "-"])
    return rows


def _bundled_reference(name: str) -> Path | None:
    from workbench.core.reference.heads import reference_head_path

    sex = name.rsplit("_", 1)[-1] if name.startswith("reference_") else ""
    try:
        path = reference_head_path(sex) if sex in ("f", "m") else Path(name)
    except HeadShopError:
        return None
    return path if path.is_file() else None


def _norm_tables_used(case: Case) -> dict[str, list]:
    """norm table name or file -> the heads and steps that used it."""
    used: dict[str, list] = {}
    for role, head in case.heads().items():
        for step in (head.metadata or {}).get("history", []):
            if isinstance(step, dict) and step.get("operation") == "age":
                for name in step.get("norms", []):
                    used.setdefault(str(name), [])
                    if role not in used[str(name)]:
                        used[str(name)].append(role)
    for entry in case.audit.effective():
        if entry.operation == "age" and entry.parameters.get("table"):
            used.setdefault(str(entry.parameters["table"]), []).append(f"age #{entry.id}")
    try:                                          # the tables this report's z-scores come from
        from workbench.core.anthropometry import load_norms

        for table in load_norms([case.norm_table] if case.norm_table else None).tables:
            used.setdefault(table.name, []).append("this report's z-scores")
    except (ImportError, HeadShopError):
        pass
    return used


def _table_origin(table: str) -> str:
    try:
        from workbench.core.anthropometry import load_norms

        found = [t for t in load_norms([table] if Path(table).suffix else None).tables
                 if t.name == table or str(t.origin) == table]
    except (ImportError, HeadShopError):
        return ""
    return str(found[0].origin) if found else ""


def landmark_section(case: Case) -> Section:
    rows = [[lm.name, *(_fmt(float(c)) for c in lm.position), lm.state]
            for lm in sorted(case.landmarks.values(), key=lambda lm: lm.name)]
    return Section("Landmarks placed on the scan (scan frame)", ["name", "x", "y", "z", "status"], rows,
                   missing="" if rows else "no landmarks were placed on a scan in this case.")


def head_landmark_section(case: Case) -> Section:
    head = case.head
    if head is None:
        return Section("Landmarks of the current head", missing="the case has no head yet.")
    pos = head.landmark_positions()
    skin = set(head.skin_landmarks.names)
    rows = [[n, "skin" if n in skin else "skull", *(_fmt(float(c)) for c in pos[n]),
             head.landmark_status.get(n, "reference")] for n in head.skin_landmarks.names + head.skull_landmarks.names]
    return Section("Landmarks of the current head (standard frame, mm)", ["name", "layer", "x", "y", "z", "status"],
                   rows)


MEASURE_HEADER = ["measurement", "kind", "hard", "value", "norm mean", "norm SD", "z", "target", "achieved", "error"]
RECORD_FIELDS = ("step", "to_age", "id", "kind", "landmarks", "hard", "source", "value", "norm_mean", "norm_sd",
                 "z", "mu_to", "sd_to", "target", "achieved", "error", "skipped", "scale_estimated")


def _aging_records(age: float, metrics: dict, from_age) -> list[dict]:
    out = []
    for m in metrics.get("measurements", []):
        cur, mu, sd = m.get("current"), m.get("mu_from"), m.get("sd_from")
        tgt, ach = m.get("target"), m.get("achieved")
        out.append({"step": f"{from_age:g} -> {age:g}" if isinstance(from_age, (int, float)) else f"-> {age:g}",
                    "to_age": age, "id": m.get("id", ""), "kind": m.get("kind", ""),
                    "landmarks": " ".join(m.get("landmarks", [])), "hard": m.get("hard"), "source": m.get("source", ""),
                    "value": cur, "norm_mean": mu, "norm_sd": sd,
                    "z": m["z_from"] if m.get("z_from") is not None
                    else (cur - mu) / sd if None not in (cur, mu, sd) and sd else None,
                    "mu_to": m.get("mu_to"), "sd_to": m.get("sd_to"), "target": tgt, "achieved": ach,
                    "error": ach - tgt if None not in (tgt, ach) else None, "skipped": m.get("skipped", ""),
                    "scale_estimated": bool(m.get("scale_estimated", False))})
    return out


def current_records(case: Case) -> tuple[list[dict], str]:
    """Measurements of the current head at the case's age and sex, and why there are none ('' if there are)."""
    if case.head is None:
        return [], "the case has no head to measure."
    age = case.age if case.age is not None else case.head.age
    try:
        from workbench.core.anthropometry import load_norms
        from workbench.core.anthropometry.measure import measure_head

        values = measure_head(case.head, load_norms([case.norm_table] if case.norm_table else None), case.sex, age)
    except (ImportError, HeadShopError) as exc:
        return [], f"measurements are not available ({exc})."
    estimated = scale_estimated(case.head)       # every size-based row carries it (issue 15 item 4)
    return [{"step": f"current ({age:g} y)", "to_age": None, "id": v.id, "kind": v.kind,
             "landmarks": " ".join(v.landmarks), "hard": None, "source": v.source, "value": v.value,
             "norm_mean": v.mean, "norm_sd": v.sd, "z": v.z, "mu_to": None, "sd_to": None, "target": None,
             "achieved": None, "error": None, "skipped": v.skipped, "scale_estimated": estimated} for v in values], ""


def measurement_records(case: Case) -> list[dict]:
    """Every measurement row of the case (RECORD_FIELDS): per aging step, or of the current head without one."""
    out = []
    for age in sorted(case.aged):
        frm = case.age if case.age is not None else case.aged[age].metadata.get("from_age", "?")
        out += _aging_records(age, case.aging_metrics.get(age, {}), frm)
    return out if case.aged else current_records(case)[0]


def measurement_sections(case: Case) -> list:
    if not case.aged:
        records, why = current_records(case)
        age = case.age if case.age is not None else (case.head.age if case.head is not None else 0)
        title = f"Measurements of the current head (age {age:g}, sex {case.sex})"
        note = size_note(case.head, records) if case.head is not None else ""
        return [_measure_section(title, records, why or "no tabulated measurement could be taken on this head.",
                                 note + "no aging step: target, achieved and error are empty.")]
    out = []
    for age in sorted(case.aged):
        records = [r for r in measurement_records(case) if r["to_age"] == age]
        step = records[0]["step"] if records else f"-> {age:g}"
        aged = {m.get("id"): m.get("z_to") for m in case.aging_metrics.get(age, {}).get("measurements", [])}
        note = size_note(case.aged[age], records, aged, age) + _dentition_note(case.aging_metrics.get(age, {}), age)
        out.append(_measure_section(f"Measurements, age {step.replace('->', '→')} years", records,
                                    "the aging step recorded no measurement table.",
                                    note + "value, norm and z at the current age; target and achieved at the target "
                                    "age (mm); hard = tabulated constraint."))
    return out


def _dentition_note(metrics: dict, age: float) -> str:
    """The aged head's teeth (primary, permanent, erupting, unerupted), when the aging step recorded them."""
    from workbench.core.model.dentition import summary

    teeth = metrics.get("dentition")
    line = summary(age, teeth) if teeth else ""
    return f"{line[:1].upper()}{line[1:]}. " if line else ""


def size_note(head, records: list, z_aged: dict | None = None, age: float | None = None) -> str:
    """Honest scale in a measurement table's note: SCALE ESTIMATED, and each z-score beyond ±4 (of ``records`` at
    the current age, and ``z_aged`` id -> z at the target age of an aging step) with its likely causes (issue 15
    item 4); skeletal measurements name the radiographic norms first."""
    from workbench.core.model.landmarks import catalogue

    bone = {r["id"] for r in records if r["landmarks"].split()[:1] and r["landmarks"].split()[0] in
            catalogue().skull_names}
    lines = [scale_note(head)] if scale_estimated(head) else []
    for skull in (False, True):
        cause = SKULL_CAUSE if skull else ""
        lines += extreme_z_warnings(head, [(r["id"], r["z"]) for r in records if (r["id"] in bone) == skull],
                                    "at the current age", cause)
        if z_aged is not None and age is not None:
            lines += extreme_z_warnings(head, [(i, z) for i, z in z_aged.items() if (i in bone) == skull],
                                        f"at {age:g} y (aged)", cause)
    return "".join(f"{line} " for line in lines)


def _measure_section(title: str, records: list, missing: str, note: str) -> Section:
    hard = {True: "yes", False: "no", None: "—"}
    rows = [[r["id"], r["kind"], hard.get(r["hard"], "—"), _fmt(r["value"]), _fmt(r["norm_mean"]),
             _fmt(r["norm_sd"]), _fmt(r["z"]), _fmt(r["target"]), _fmt(r["achieved"]), _fmt(r["error"])]
            for r in records if r["value"] is not None]
    skipped = [(r["skipped"] if r["skipped"].startswith(r["id"]) else f"{r['id']}: {r['skipped']}").rstrip(".")
               for r in records if r["skipped"]]
    if skipped:
        note += f" Not used ({len(skipped)}): " + "; ".join(skipped[:6]) + ("; …" if len(skipped) > 6 else "")
    return Section(title, MEASURE_HEADER, rows, missing="" if rows else missing, note=note)


def fit_distances(case: Case) -> np.ndarray | None:
    """Per-vertex scan-to-skin distance (mm) of the fitted head, if the fit recorded it."""
    head = case.fitted
    if head is None:
        return None
    for key in ("fit_distance", "scan_distance", "distance"):
        if key in head.skin_fields:
            return np.asarray(head.skin_fields[key], dtype=float).reshape(-1)
    return None


def fit_section(case: Case) -> Section:
    if case.fitted is None:
        return Section("Fit quality", missing="no fit: this case has no head fitted to a scan, so there is no "
                                              "scan-to-skin distance to report.")
    rows = confidence_rows(case.fit_metrics)
    d = fit_distances(case)
    if d is not None and np.isfinite(d).any():
        d = np.abs(d[np.isfinite(d)])
        rows += [["skin vertices with a scan counterpart", str(len(d))],
                 ["skin → scan: median (mm)", _fmt(np.median(d), 3)], ["skin → scan: mean (mm)", _fmt(d.mean(), 3)],
                 ["skin → scan: 95th percentile (mm)", _fmt(np.percentile(d, 95), 3)],
                 ["skin → scan: maximum (mm)", _fmt(d.max(), 3)]]
    for k, v in sorted(case.fit_metrics.items()):
        if k in CONFIDENCE_KEYS:
            continue
        if isinstance(v, (int, float, str, bool)):
            rows.append([FIT_LABELS.get(k, k.replace("_", " ")), _fmt(v, 3)])
        elif isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v):
            rows.append([FIT_LABELS.get(k, k.replace("_", " ")), ", ".join(_fmt(x, 3) for x in v)])
    note = ("skin → scan: from each fitted skin vertex to the scan where the scan has data there; "
            "scan → skin: from points sampled on the scan to the fitted skin.")
    if case.fit_metrics.get("confidence_mark"):
        note = (f"{case.fit_metrics['confidence_mark']}: the fit's self-check found this fit doubtful and it was "
                f"kept on request ({case.fit_metrics.get('confidence_reasons', '')}); every measurement from it is "
                "suspect. " + note)
    if case.fit_metrics.get("mid_air_landmarks"):
        note += (" Mid-air landmarks have no scan data under them: they are the reference's, carried by the warp, "
                 "not measured.")
    return Section("Fit quality", ["statistic", "value"], rows,
                   missing="" if rows else "the fit recorded no distance statistics.", note=note)


CONFIDENCE_KEYS = ("confidence", "confidence_threshold", "confidence_mark", "low_confidence_accepted",
                   "face_coverage", "mid_air_landmarks", "partial_face", "confidence_reasons", "anchors")


def confidence_rows(metrics: dict) -> list:
    """The self-check's rows (core/fitting/confidence.py), first in the fit table; none for older fits."""
    if "confidence" not in metrics:
        return []
    mark = metrics.get("confidence_mark") or "passed"
    rows = [["self-check confidence (0-1)", f"{_fmt(metrics['confidence'], 2)} "
                                            f"(threshold {_fmt(metrics.get('confidence_threshold'), 2)}): {mark}"]]
    if metrics.get("confidence_reasons"):
        rows.append(["what looks wrong", str(metrics["confidence_reasons"])])
    if "face_coverage" in metrics:
        share = f"{_fmt(100 * metrics['face_coverage'], 0)} %"
        rows.append(["face coverage (share of the face with scan data)", share])
    rows.append(["mid-air face landmarks (no scan data)", str(metrics.get("mid_air_landmarks") or "none")])
    if metrics.get("partial_face"):
        from workbench.core.fitting.confidence import PARTIAL_NOTE  # lazily: the fitting stack is heavy

        rows.append(["partial face", PARTIAL_NOTE])
    if metrics.get("anchors"):
        rows.append(["anchored on the scan's own relief (automatic fit)", str(metrics["anchors"])])
    return rows


FIT_LABELS = {"median_mm": "scan → skin: median (mm)", "p95_mm": "scan → skin: 95th percentile (mm)",
              "points": "scan sample points with a skin counterpart", "fraction": "fraction of scan points used",
              "iterations": "refinement iterations", "pairs_per_iteration": "landmark pairs per iteration",
              "convergence_mm": "change per iteration (median, mm)", "seconds": "fit time (s)"}


def audit_section(case: Case) -> Section:
    rows = []
    for e in case.audit:
        params = ", ".join(f"{k}={_short(v)}" for k, v in e.parameters.items())
        if e.undoes is not None:
            params = f"reverts #{e.undoes}"
        hashes = "; ".join(f"{k} {v[:12]}" for k, v in {**e.inputs, **{f'→{k}': v for k, v in e.outputs.items()}}
                           .items())
        rows.append([str(e.id), e.time, e.operation, params, hashes])
    return Section("Audit log", ["#", "time (UTC)", "operation", "parameters", "SHA-256 (first 12)"], rows,
                   missing="" if rows else "the audit log is empty.",
                   note="reproduce the result with: headshop replay CASE")


def _short(v) -> str:
    if isinstance(v, float):
        text = f"{v:.4g}"
    elif isinstance(v, list) and all(isinstance(x, (int, float)) for x in v):
        text = "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
    else:
        text = str(v) if not isinstance(v, dict) else f"{{{len(v)} items}}"
    return text if len(text) <= 48 else text[:45] + "…"


def citations(case: Case) -> list:
    out = [KAHLER_2002, FARKAS_1994]
    for metrics in case.aging_metrics.values():
        for m in metrics.get("measurements", []):
            # "derived: ..." rows explain a rule (no published figure): not citations; " | " joins two sources.
            for src in (x.strip() for x in str(m.get("source") or "").split(" | ")):
                if src and not src.startswith("derived") and src not in out:
                    out.append(src)
    if len(out) == 2:
        out += norm_table_sources(case)
    return out


def norm_table_sources(case: Case) -> list:
    try:
        from workbench.core.anthropometry import load_norms

        norms = load_norms([case.norm_table] if case.norm_table else None)
    except (ImportError, HeadShopError):
        return []
    out = []
    for table in norms.tables:
        for _, row in table.rows:
            src = row.get("source", "").split(";")[0].strip()
            if src and src not in out:
                out.append(src)
    return out


def missing_steps(case: Case) -> list:
    out = []
    if not case.scans:
        out.append("No scan: this case was not made from a scan (it starts from a head file or the reference).")
    if case.fitted is None:
        out.append("No fit: no head has been fitted to a scan; fit quality is not reported.")
    recorded = [e for e in case.audit if e.operation.startswith("age (recorded")]
    if not case.aged and recorded:
        p = recorded[-1].parameters
        kept = case.head is not None and any(k in case.head.skin_fields for k in UNCERTAINTY_FIELDS)
        out.append(f"No aging step in this case: the head file was aged by a headshop command from "
                   f"{p.get('from', '?')} to {p.get('to', '?')} years (see the audit log); a head file does not "
                   "keep the measurement table of that step" + (" (it keeps its uncertainty map, shown below)."
                                                                  if kept else " nor its uncertainty map."))
    elif not case.aged:
        out.append("No aging: no age change has been computed; only the current age is shown and there is no "
                   "uncertainty map.")
    return out


def gather(case: Case, title: str = "Head Shop case report") -> ReportContent:
    return ReportContent(
        title=title, identification=identification(case), inputs=inputs_section(case), method=METHOD,
        citations=citations(case), landmarks=landmark_section(case), head_landmarks=head_landmark_section(case),
        measurements=measurement_sections(case), fit=fit_section(case), audit=audit_section(case),
        missing=missing_steps(case), surgery=surgery_sections(case),
        generated=datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"))


SURGERY_MOVED_MM = 0.1     # landmarks and measurements that changed less than this (mm) are left out


def surgery_steps(case: Case) -> list[tuple]:
    """(entry, head before, head after) of every surgery step in force whose heads the case holds (the before head
    may also be a bundled reference head, as replay finds it)."""
    pool = {head_sha256(h): h for h in case.heads().values()}
    out = []
    for entry in case.audit.effective():
        if entry.operation != "surgery":
            continue
        after = pool.get(entry.outputs.get("head", ""))
        before = pool.get(entry.inputs.get("head", "")) or reference_with(case, entry.inputs.get("head", ""))
        if after is not None and before is not None:
            out.append((entry, before, after))
    return out


def surgery_sections(case: Case) -> list:
    """Per surgery step: the plan, and the landmark and measurement changes from the head before to the head after
    (mm, standard frame), largest first."""
    from workbench.core.anthropometry import load_norms
    from workbench.core.anthropometry.measure import measure_head

    steps = surgery_steps(case)
    if not steps:
        return []
    out = []
    norms = load_norms([case.norm_table] if case.norm_table else None)
    for entry, before, after in steps:
        p = entry.parameters
        plan = ", ".join(f"{k.replace('_', ' ')} {float(v):g} {'°' if k == 'mandible_rotate' else 'mm'}"
                         for k, v in p.items() if isinstance(v, (int, float)) and not isinstance(v, bool) and v)
        rows = []
        for layer, old, new in (("skin", before.skin_landmark_positions(), after.skin_landmark_positions()),
                                ("skull", before.skull_landmark_positions(), after.skull_landmark_positions())):
            for name, position in old.items():
                d = new[name] - position
                if np.linalg.norm(d) >= SURGERY_MOVED_MM:
                    rows.append([name, layer, _fmt(d[0], 1), _fmt(d[1], 1), _fmt(d[2], 1),
                                 _fmt(float(np.linalg.norm(d)), 1)])
        rows.sort(key=lambda r: -float(r[5]))
        out.append(Section(f"Surgery #{entry.id}: landmark changes", ["landmark", "layer", "dx", "dy", "dz", "moved"],
                           rows, missing="no landmark moved.",
                           note=f"plan: {plan or 'a free segment'}; mm in the standard frame (+z forward, +y up)."))
        age = case.age if case.age is not None else before.age
        was = {v.id: v for v in measure_head(before, norms, case.sex, age)}
        changes = []
        for v in measure_head(after, norms, case.sex, age):
            b = was.get(v.id)
            if v.value is not None and b is not None and b.value is not None \
                    and abs(v.value - b.value) >= SURGERY_MOVED_MM:
                changes.append([v.id, _fmt(b.value, 1), _fmt(v.value, 1), _fmt(v.value - b.value, 1), _fmt(b.z),
                                _fmt(v.z)])
        changes.sort(key=lambda r: -abs(float(r[3])))
        out.append(Section(f"Surgery #{entry.id}: measurement changes",
                           ["measurement", "before", "after", "change", "z before", "z after"], changes,
                           missing="no tabulated measurement changed.", note="mm; z at the case's age and sex."))
        out.append(surgery_ratio_section(entry, before, after))
    return out


def surgery_ratio_section(entry, before, after) -> Section:
    """The soft-to-hard movement ratios of the step's moves that the literature reports, beside its range (from
    the heads before and after and the logged plan, as `headshop surgery --metrics` gives them)."""
    from workbench.core.surgery import soft_to_hard_ratios
    from workbench.document.operations import surgical_plan

    rows = [[r["move"].replace("_", " "), f"{r['soft']}/{r['hard']}", _fmt(r["soft_mm"], 2), _fmt(r["hard_mm"], 2),
             _fmt(r["ratio"], 2), f"{r['published'][0]:g}–{r['published'][1]:g}", "yes" if r["inside"] else "no"]
            for r in soft_to_hard_ratios(before, after, surgical_plan(entry.parameters))]
    return Section(f"Surgery #{entry.id}: soft-to-hard ratios",
                   ["move", "soft/hard", "soft mm", "hard mm", "ratio", "published", "inside"], rows,
                   missing="none of the step's moves has a published ratio (mandibular, Le Fort I and chin "
                           "advances do).",
                   note="horizontal (z) moves of the soft landmark and its bone; the literature's ranges are for "
                        "single moves (docs/surgery.md cites them).")


def integrity_lines(case: Case) -> list:
    """(label, text) lines of the case's digest and signature, printed under the audit log. Not part of ``gather``:
    the digest is taken of the case as written, and the report content stays what it was for the same case."""
    digest, what = reported_digest(case)
    lines = [("Case digest (SHA-256 over manifest, every array and this audit log)", f"{digest} ({what})")]
    sig = case.integrity.get("signature") if case.integrity.get("digest") == digest else None
    if sig:
        lines.append(("Case signature", f"Ed25519 by {sig.get('signer') or '(no name)'}, key "
                                        f"{sig.get('fingerprint', '?')}, {sig.get('time', '')}; check it with "
                                        "headshop verify CASE"))
    else:
        lines.append(("Case signature", "the case file is not signed (headshop sign CASE --key KEY)"))
    lines.append(("Check", "headshop verify CASE shows the digest of a case file; headshop verify REPORT.pdf "
                           "--case CASE checks that this report was made from it"))
    return lines
