"""The norm-table editor shows what tells a measurement's rows apart first: id, sex, age, mean, SD, n."""
import pytest

pytest.importorskip("pytestqt")
pytestmark = pytest.mark.gui


@pytest.fixture(autouse=True)
def _config_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("HEADSHOP_CONFIG_DIR", str(tmp_path / "config"))
    monkeypatch.setenv("HEADSHOP_NONINTERACTIVE", "1")


def test_sex_and_age_sit_next_to_the_id_on_screen(qtbot):
    from workbench.gui.main_window import MainWindow

    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1500, 950)
    w.show()
    qtbot.waitExposed(w)
    panel = w.norms_panel
    header, columns = panel.view.horizontalHeader(), panel.model.columns
    on_screen = [columns[header.logicalIndex(k)] for k in range(len(columns))]
    assert on_screen[:6] == ["id", "sex", "age_years", "mean_mm", "sd_mm", "n"]
    assert panel.model.columns[:3] == ["id", "landmark_a", "landmark_b"]     # the CSV keeps its column order
    w.messages.unattended = True
    w.close()
