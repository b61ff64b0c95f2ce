"""`headshop sign CASE|REPORT.pdf --key PRIVATE.pem [--signer NAME]` and `headshop sign --new-key PRIVATE.pem`.

The examiner's Ed25519 signature: of a saved case file (added to the file, which is otherwise unchanged; saving
the case with changes drops it) or of a report (a detached REPORT.pdf.sig beside it). `headshop verify` checks
both. Needs the Python package `cryptography`.
"""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("sign", help="sign a case file or a report with the examiner's Ed25519 key")
    p.add_argument("path", nargs="?", help="a case file (.hcase), a head file, or a report (.pdf)")
    p.add_argument("--key", metavar="PRIVATE.pem", help="the examiner's private key")
    p.add_argument("--signer", help="the name the signature carries (default: the case's examiner)")
    p.add_argument("--new-key", metavar="PRIVATE.pem", help="make a new key pair (PRIVATE.pem, PRIVATE.pem.pub)")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.core.errors import InputError
    from workbench.core.io import signing
    from workbench.document.integrity import sign_case_file, sign_report

    if args.new_key:
        private, public = signing.generate_key(args.new_key)
        print(f"private key {private} (keep it secret), public key {public}, fingerprint "
              f"{signing.fingerprint(signing.public_key_raw(public))}")
        return 0
    if not args.path or not args.key:
        raise InputError("give the file to sign and --key PRIVATE.pem (or --new-key PRIVATE.pem to make a key).")
    from pathlib import Path

    if not Path(args.path).is_file():
        raise InputError(f"{args.path} does not exist.")
    with open(args.path, "rb") as fh:
        is_pdf = fh.read(5) == b"%PDF-"
    if is_pdf:
        sig = sign_report(args.path, args.key, args.signer or "")
        print(f"signed {args.path}: signature in {sig}")
    else:
        block = sign_case_file(args.path, args.key, args.signer)
        print(f"signed {args.path} ({block['signer'] or 'no name'}, key {block['fingerprint']})")
    return 0
