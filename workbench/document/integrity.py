"""Tamper evidence: the digest of a case (over its manifest, every array and the audit log), the examiner's Ed25519
signature of a case file or of a report, and the checks behind ``headshop verify CASE|REPORT.pdf``.

A digest alone shows that a file is whole (an edit made without recomputing it is caught on opening); it does not
show who wrote it, since anyone can recompute it. The signature does, and the digest printed in a report ties the
report to the exact case file it was made from. A case's signature is kept in ``manifest["integrity"]`` and
covers its digest; a report's is a detached ``REPORT.pdf.sig`` (JSON) beside it, covering the PDF's SHA-256 and
the case digest printed in it.
"""
from __future__ import annotations

import json
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from workbench.core.errors import HeadFileError, HeadShopError, InputError
from workbench.core.io import signing
from workbench.core.io.atomic import atomic_open, atomic_path
from workbench.core.io.headfile import (
    archive_digest,
    open_archive,
    parse_manifest,
    read_member,
    recorded_digest,
    with_integrity,
)
from workbench.document.audit import file_sha256, jsonable
from workbench.document.case import Case
from workbench.document.casefile import FORMAT, HEAD_FORMAT, _read_manifest, case_payload, open_case
from workbench.document.replay import stored_vs_log

SIGNATURE_SUFFIX = ".sig"
SIGNATURE_FORMAT = "headshop-signature"
MAX_SIGNATURE_BYTES = 64 << 10
# How a report carries the digest of its case in the PDF's document information (Keywords), for verify to read.
PDF_DIGEST_TAG = "headshop-case-digest:"
_PDF_DIGEST = re.compile(rb"headshop-case-digest:([0-9a-f]{64})")


def case_digest(case: Case) -> str:
    """The digest the case would be saved with now (what write_case records), from the case in memory."""
    manifest, members = case_payload(case)
    return with_integrity(jsonable(manifest), members)["integrity"]["digest"]


def reported_digest(case: Case) -> tuple[str, str]:
    """(digest, what it is of) for a report: the saved file's when the case is saved and unchanged, else the
    digest of the case as it is now (what it would be saved with)."""
    if case.path is not None and not case.dirty and case.integrity.get("digest"):
        return case.integrity["digest"], f"of the case file {Path(case.path).name} as saved"
    return case_digest(case), "of the case as reported (not saved as it is now: save it to get a file with it)"


def file_integrity(path) -> dict:
    """{digest, signature?} recorded in a case or head file (read from the manifest only, not checked)."""
    manifest, zf = _read_manifest(Path(path))
    zf.close()
    block = manifest.get("integrity")
    if not isinstance(block, dict):
        block = {}
    out = {"digest": recorded_digest(manifest)} if recorded_digest(manifest) else {}
    if isinstance(block.get("signature"), dict):
        out["signature"] = block["signature"]
    return out


def case_statement(digest: str) -> dict:
    return {"kind": "headshop-case", "digest": digest}


def report_statement(pdf: Path) -> dict:
    data = pdf.read_bytes()
    found = _PDF_DIGEST.search(data)
    return {"kind": "headshop-report", "file": pdf.name, "sha256": file_sha256(pdf), "bytes": len(data),
            "case_digest": found.group(1).decode() if found else ""}


@dataclass
class Verification:
    """What ``headshop verify`` found: one (ok, text) line per check; ok None = said for information."""

    path: str
    kind: str                                    # case | head | report
    digest: str = ""
    lines: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return any(ok for ok, _ in self.lines) and not any(ok is False for ok, _ in self.lines)

    def add(self, ok: bool | None, text: str) -> None:
        self.lines.append((ok, text))

    def summary(self) -> str:
        mark = {True: "ok  ", False: "FAIL", None: "note"}
        body = [f"{mark[ok]} {text}" for ok, text in self.lines]
        verdict = "verified" if self.ok else "NOT verified"
        return "\n".join([f"{self.path} ({self.kind})", *body, f"verify: {verdict}"])

    def to_json(self) -> dict:
        return {"path": self.path, "kind": self.kind, "digest": self.digest, "verified": self.ok,
                "checks": [{"ok": ok, "text": text} for ok, text in self.lines]}


def _check_signature(v: Verification, block, statement: dict, key: bytes | None, what: str) -> None:
    if block is None:
        if key is not None:
            v.add(False, f"the {what} is not signed, and a signature by key {signing.fingerprint(key)} was asked for")
        else:
            v.add(None, f"the {what} is not signed (the digest shows it is whole, not who made it)")
        return
    try:
        ok, text = signing.check(block, statement, key)
    except signing.SigningUnavailable as exc:
        v.add(False, f"the {what} is signed, but the signature cannot be checked here: {exc}")
        return
    v.add(ok, text)


def verify_case_file(path, key: bytes | None = None) -> Verification:
    """Recompute a case or head file's digest and compare it with the recorded one, check its signature, and
    check that every stored head is the logged result of its operation."""
    path = Path(path)
    manifest, zf = _read_manifest(path)
    v = Verification(str(path), "case" if manifest["format"] == FORMAT else "head")
    with zf:
        have = archive_digest(manifest, zf, str(path))
    v.digest = have
    want = recorded_digest(manifest)
    if want is None:
        v.add(False, f"no digest is recorded in the file (written before Head Shop recorded digests); its digest "
                     f"now is {have}; save it again with this Head Shop to record one")
    elif want == have:
        v.add(True, f"digest matches: {have}")
    else:
        v.add(False, f"digest does NOT match: recorded {want}, content {have}; the file was changed after Head "
                     "Shop wrote it")
    block = manifest.get("integrity", {}).get("signature") if isinstance(manifest.get("integrity"), dict) else None
    _check_signature(v, block, case_statement(have), key, "file")
    if want == have and manifest["format"] == FORMAT:
        try:
            case = open_case(path)
        except HeadShopError as exc:
            v.add(False, f"the case does not open: {exc}")
            return v
        problems = stored_vs_log(case)
        for p in problems:
            v.add(False, p)
        if not problems:
            v.add(True, "every stored head is the logged result of its operation (run `headshop replay` to "
                        "recompute them and their metrics)")
    return v


def verify_report(pdf, key: bytes | None = None, case_path=None) -> Verification:
    """Check a report's detached signature (REPORT.pdf.sig) and, with ``case_path``, that it was made from that
    case file (the digest printed in it equals the case file's)."""
    pdf = Path(pdf)
    if not pdf.is_file():
        raise InputError(f"report {pdf} does not exist.")
    statement = report_statement(pdf)
    v = Verification(str(pdf), "report", statement["sha256"])
    v.add(None, f"SHA-256 of the PDF: {statement['sha256']}")
    if statement["case_digest"]:
        v.add(None, f"case digest printed in the report: {statement['case_digest']}")
    else:
        v.add(None, "the report carries no case digest (made by an older Head Shop)")
    sig = pdf.with_name(pdf.name + SIGNATURE_SUFFIX)
    block = None
    if sig.is_file():
        block = _read_signature_file(sig)
    _check_signature(v, block, statement, key, "report")
    if case_path is not None:
        case_v = verify_case_file(case_path)
        v.lines += [(ok, f"case {Path(case_path).name}: {text}") for ok, text in case_v.lines]
        if statement["case_digest"] == case_v.digest:
            v.add(True, f"the report was made from {Path(case_path).name} as it is now (digests match)")
        else:
            v.add(False, f"the report was NOT made from {Path(case_path).name} as it is now (report: "
                         f"{statement['case_digest'] or 'none'}, case file: {case_v.digest})")
    elif block is None:
        v.add(False, "nothing vouches for this report: it is not signed and no case file was given (--case)")
    return v


def _read_signature_file(sig: Path) -> dict:
    raw = sig.read_bytes()
    if len(raw) > MAX_SIGNATURE_BYTES:
        raise InputError(f"{sig} is {len(raw)} bytes; a signature file is under {MAX_SIGNATURE_BYTES}.")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"{sig} is not a Head Shop signature file ({type(exc).__name__}).") from None
    if not isinstance(doc, dict) or doc.get("format") != SIGNATURE_FORMAT or not isinstance(doc.get("signature"),
                                                                                           dict):
        raise InputError(f"{sig} is not a Head Shop signature file (format {SIGNATURE_FORMAT}).")
    return doc["signature"]


def verify(path, key_path=None, case_path=None) -> Verification:
    """``headshop verify``: a report (.pdf) or a case / head file, told apart by content."""
    key = signing.public_key_raw(key_path) if key_path else None
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path} does not exist.")
    with open(path, "rb") as fh:
        is_pdf = fh.read(5) == b"%PDF-"
    if is_pdf:
        return verify_report(path, key, case_path)
    if case_path is not None:
        raise InputError("--case goes with a report: `headshop verify REPORT.pdf --case CASE`.")
    return verify_case_file(path, key)


# ---------------------------------------------------------------- signing


def sign_case_file(path, key_path, signer: str | None = None) -> dict:
    """Sign a saved case (or head) file in place, atomically: its content is unchanged, the signature of its digest
    is added to ``manifest["integrity"]``. Refuses a file whose content does not match its digest."""
    path = Path(path)
    zf = open_archive(path, "case or head file")
    with zf:
        manifest = parse_manifest(read_member(zf, "manifest.json", str(path)), str(path))
        if manifest.get("format") not in (FORMAT, HEAD_FORMAT):
            raise HeadFileError(f"{path} is not a Head Shop case or head file.")
        want, have = recorded_digest(manifest), archive_digest(manifest, zf, str(path))
        if want is None:
            raise HeadFileError(f"{path} has no digest recorded; open and save it with this Head Shop, then sign.")
        if want != have:
            raise HeadFileError(f"{path} does not match its recorded digest (changed after it was written); it is "
                                "not signed.")
        info = manifest.get("case", {}).get("info", {}) if isinstance(manifest.get("case"), dict) else {}
        who = signer if signer is not None else str(info.get("examiner", "") if isinstance(info, dict) else "")
        block = signing.sign(case_statement(have), key_path, who)
        manifest["integrity"]["signature"] = block
        with atomic_path(path, suffix=".tmp") as tmp, zipfile.ZipFile(tmp, "w") as out:
            out.writestr(zipfile.ZipInfo("manifest.json", zf.getinfo("manifest.json").date_time),
                         json.dumps(manifest, indent=1), compress_type=zipfile.ZIP_DEFLATED)
            for info in zf.infolist():
                if info.filename != "manifest.json":
                    out.writestr(info, read_member(zf, info.filename, str(path)))
    return block


def sign_report(pdf, key_path, signer: str = "") -> Path:
    """Write ``REPORT.pdf.sig``: the examiner's signature of the PDF's SHA-256 and of the case digest printed in it."""
    pdf = Path(pdf)
    with open(pdf, "rb") as fh:
        if fh.read(5) != b"%PDF-":
            raise InputError(f"{pdf} is not a PDF file.")
    block = signing.sign(report_statement(pdf), key_path, signer)
    sig = pdf.with_name(pdf.name + SIGNATURE_SUFFIX)
    with atomic_open(sig, "w", encoding="utf-8") as fh:
        json.dump({"format": SIGNATURE_FORMAT, "version": 1, "signature": block}, fh, indent=1)
    return sig
