"""What the workbench opens (no Qt): the session that follows the open case, and every kind of file it opens."""
from __future__ import annotations

import pickle

import numpy as np
import pytest

from workbench.core.errors import HeadFileError, HeadShopError
from workbench.core.io.headfile import save_head
from workbench.core.io.meshio import write_mesh
from workbench.document import Case, CommandStack, PlaceLandmark, SetParameter, save_case
from workbench.document import autosave as autosave_mod
from workbench.document.opening import is_reference, load_scan_mesh, open_document, opened_message
from workbench.document.session import Session


@pytest.fixture(autouse=True)
def _config(tmp_path, monkeypatch):
    monkeypatch.setenv("HEADSHOP_CONFIG_DIR", str(tmp_path / "config"))


@pytest.fixture()
def older_male_head_file(tmp_path, reference_head):
    """A head file as a `headshop` command writes one, of a 40-year-old man."""
    head = reference_head.copy()
    head.metadata.update(sex="m", age=40.0)
    return save_head(head, tmp_path / "humface.head"), head


@pytest.fixture()
def scan_in_cm(tmp_path, reference_head):
    """The reference skin written in centimetres, as a scanner might."""
    skin = reference_head.skin
    write_mesh(skin.with_vertices(skin.vertices / 10.0), tmp_path / "face.ply")
    return tmp_path / "face.ply"


# -- the session ---------------------------------------------------------------------------------------
def test_the_session_relays_the_open_cases_events_and_says_when_another_is_loaded():
    session = Session()
    heard = []
    session.events.connect(lambda e: heard.append((e.kind, dict(e.detail))))
    first = session.case
    CommandStack(first).push(SetParameter("sex", "m"))
    assert [k for k, _ in heard] == ["dirty", "parameters", "audit"]
    heard.clear()
    second = Case()
    session.open(second)
    assert session.case is second
    assert heard == [("loaded", {"title": "untitled"})]
    heard.clear()
    CommandStack(first).push(SetParameter("sex", "f"))      # the closed case is no longer heard
    assert heard == []
    CommandStack(second).push(PlaceLandmark("prn", (0.0, 0.0, 1.0)))
    assert [k for k, _ in heard] == ["dirty", "landmarks", "audit"]


def test_a_case_sent_to_a_job_travels_without_its_scan_mesh(scan_in_cm):
    case = open_document(scan_in_cm)
    assert case.scan_mesh is not None
    sent = pickle.loads(pickle.dumps(case))
    assert sent.scan_mesh is None and case.scan_mesh is not None
    assert sent.scan.sha256 == case.scan.sha256


# -- opening -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("spec, sex", [("reference", "f"), ("reference:f", "f"), ("reference:m", "m")])
def test_the_reference_opens_as_a_clean_case_around_the_bundled_head(spec, sex):
    case = open_document(spec)
    assert is_reference(spec)
    assert case.head is not None and case.head.sex == sex
    assert (case.sex, case.age) == (sex, 25.0)
    assert case.scan is None and case.scan_mesh is None and not case.dirty and case.path is None
    assert opened_message(spec, case) == f"Reference head ({'female' if sex == 'f' else 'male'}, 25 years)"


def test_a_head_file_opens_as_a_new_case_with_the_heads_own_sex_and_age(older_male_head_file):
    path, head = older_male_head_file
    case = open_document(path)
    assert (case.sex, case.age) == ("m", 40.0)
    np.testing.assert_allclose(case.head.skin.vertices, head.skin.vertices)
    assert case.path is None, "saving must ask for a case name, never overwrite the head file"
    assert opened_message(path, case) == "Opened humface.head (male, 40 years)"


def test_a_case_file_opens_as_it_was_saved(tmp_path, older_male_head_file):
    path, _ = older_male_head_file
    case = open_document(path)
    CommandStack(case).push(SetParameter("age", 41.5))
    save_case(case, tmp_path / "case.hcase")
    again = open_document(tmp_path / "case.hcase")
    assert (again.sex, again.age, again.path) == ("m", 41.5, tmp_path / "case.hcase")
    assert not again.dirty


def test_a_case_file_recovers_its_newer_autosave_when_asked(tmp_path, older_male_head_file):
    path, _ = older_male_head_file
    case = open_document(path)
    save_case(case, tmp_path / "case.hcase")
    CommandStack(case).push(SetParameter("age", 50.0))
    autosave_mod.autosave(case)
    assert open_document(tmp_path / "case.hcase").age == 40.0
    recovered = open_document(tmp_path / "case.hcase", recover=True)
    assert recovered.age == 50.0 and recovered.dirty


def test_a_scan_opens_as_a_new_case_with_its_mesh_in_mm(scan_in_cm, reference_head):
    case = open_document(scan_in_cm)
    assert case.scan is not None and case.head is None and case.dirty
    assert case.scan.unit_report["unit"] == "cm"
    np.testing.assert_allclose(case.scan_mesh.extent(), reference_head.skin.extent(), rtol=1e-4)
    assert opened_message(scan_in_cm, case).startswith("Opened face.ply — unit cm assumed")


def test_the_scan_a_case_file_names_is_read_on_opening(tmp_path, scan_in_cm):
    save_case(open_document(scan_in_cm), tmp_path / "case.hcase")
    case = open_document(tmp_path / "case.hcase")
    assert case.scan is not None and case.scan_mesh is None
    load_scan_mesh(case)
    assert case.scan_mesh is not None and case.scan_mesh.n_vertices > 1000


def test_what_cannot_be_opened_says_why(tmp_path):
    with pytest.raises(HeadShopError, match="no such file"):
        open_document(tmp_path / "missing.head")
    damaged = tmp_path / "damaged.head"
    damaged.write_bytes(b"not a zip")
    with pytest.raises(HeadFileError, match="not a Head Shop case or head file"):
        open_document(damaged)
