"""A refactoring changes no result: a fit, an aging and a report's content hash as they did before it."""
import json

import pytest
from identical_results import RECORD, digests


@pytest.mark.slow
def test_fit_aging_and_report_are_identical_to_the_recorded_ones():
    recorded = json.loads(RECORD.read_text())
    now = digests()
    changed = {k: (recorded[k][:12], now[k][:12]) for k in recorded if recorded[k] != now.get(k)}
    assert not changed, f"results differ from the recorded ones (recorded, now): {changed}"
