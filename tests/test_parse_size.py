"""The one picture-size parser (report/export_media.parse_size) of `headshop render`, `export --png` and
`simulate --video`: WIDTHxHEIGHT or one number for a square, each side 16..8192 pixels, nothing else."""
import pytest

from workbench.core.errors import InputError
from workbench.report.export_media import parse_size


@pytest.mark.parametrize("text, size", [("1600x1200", (1600, 1200)), ("1024X768", (1024, 768)),
                                        ("1024", (1024, 1024)), ("16x8192", (16, 8192)), (" 96x96 ", (96, 96))])
def test_the_sizes_the_docs_promise_are_read(text, size):
    assert parse_size(text) == size


@pytest.mark.parametrize("text", ["big", "", "1600x", "x1200", "1600x1200x3", "1600*1200", "1_600x1_200",
                                  "+1600x1200", "1600.0x1200", "1600 x 1200", "-16x16"])
def test_anything_else_is_refused_with_the_form_to_write(text):
    with pytest.raises(InputError, match="WIDTHxHEIGHT"):
        parse_size(text)


@pytest.mark.parametrize("text", ["15x100", "100x8193", "0", "0x0", "99999x99999"])
def test_a_side_outside_16_to_8192_pixels_is_refused(text):
    with pytest.raises(InputError, match="between 16 and 8192"):
        parse_size(text)


def test_the_render_command_uses_the_same_parser(tmp_path, capsys):
    from workbench.cli import main

    assert main(["render", "reference", "-o", str(tmp_path / "a.png"), "--size", "8x8"]) == 1
    assert "between 16 and 8192" in capsys.readouterr().err and list(tmp_path.iterdir()) == []
