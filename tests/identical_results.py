"""SHA-256 of a fit, an aging and a report's content, made the same way before and after a refactoring.

``python tests/identical_results.py --record`` writes tests/data/identical_results.json (done once, on the code
before the layout redesign); tests/test_identical_results.py recomputes and compares.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

RECORD = Path(__file__).parent / "data" / "identical_results.json"


def _sha(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def digests() -> dict:
    from fitting_synth import GIVEN, face_scan, smooth_warp, truth_landmarks

    from workbench.core.aging import age_head
    from workbench.core.fitting import fit_head
    from workbench.core.reference.heads import load_reference
    from workbench.document.case import Case
    from workbench.report.content import gather

    ref = load_reference("f")
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=3))
    scan = face_scan(skin, seed=3)
    fit = fit_head(scan, ref, {n: truth[n] for n in GIVEN}, iterations=2)
    fitted = fit.head
    aged = age_head(load_reference("f"), 10.0, sex="f").head
    content = dataclasses.asdict(gather(Case.from_head(aged, source="reference")))
    content.pop("generated")
    for row in content["audit"]["rows"]:          # the audit log's clock time is the one thing meant to differ
        row[1] = ""
    # ... and the installed package versions (the environment, pinned by the lock, not a result)
    content["identification"] = [r for r in content["identification"] if not str(r[0]).startswith("Packages")]
    return {
        "fit_skin": _sha(fitted.skin.vertices, fitted.skin.faces),
        "fit_skull": _sha(fitted.skull.vertices, fitted.mandible.vertices),
        "fit_landmarks": _sha(fitted.skin_landmarks.points.positions(fitted.skin)),
        "aged_skin": _sha(aged.skin.vertices),
        "aged_bones": _sha(aged.skull.vertices, aged.mandible.vertices),
        # The bundled files are named by their path: the checkout's own folder is left out, so a clone elsewhere
        # hashes the same.
        "report_content": hashlib.sha256(json.dumps(content, sort_keys=True, default=str)
                                         .replace(str(Path(__file__).resolve().parents[1]), "<checkout>")
                                         .encode()).hexdigest(),
    }


if __name__ == "__main__":
    result = digests()
    if "--record" in sys.argv:
        RECORD.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
