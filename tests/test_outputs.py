"""Output paths checked before the work: folders, read-only files, unwritable folders, formats."""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from egonemo.config import atomic_write_bytes
from egonemo.errors import OutputError
from egonemo.outputs import MAP_FORMATS, PLOT_FORMATS, check_output, format_of


@pytest.mark.parametrize(
    ("name", "formats", "expected"),
    [
        ("mod.csv", MAP_FORMATS, "csv"),
        ("MOD.NPZ", MAP_FORMATS, "npz"),
        ("mod.json", MAP_FORMATS, "json"),
        ("map.png", PLOT_FORMATS, "png"),
        ("map.svg", PLOT_FORMATS, "svg"),
        ("map.pdf", PLOT_FORMATS, "pdf"),
    ],
)
def test_the_suffix_names_the_format(name: str, formats: dict[str, str], expected: str) -> None:
    assert format_of(Path(name), formats) == expected


@pytest.mark.parametrize(
    ("name", "formats", "shown"),
    [
        ("map.xyz", PLOT_FORMATS, ".xyz"),
        ("mod", MAP_FORMATS, "(none)"),
        ("m.png", MAP_FORMATS, ".png"),
    ],
)
def test_a_suffix_of_no_format_is_refused_naming_it(
    name: str, formats: dict[str, str], shown: str
) -> None:
    with pytest.raises(
        OutputError, match=rf"its suffix {re.escape(shown)} names no format written here; expected"
    ):
        format_of(Path(name), formats)


def test_an_explicit_format_overrides_the_suffix_and_is_checked() -> None:
    assert format_of(Path("mod.txt"), MAP_FORMATS, override="csv") == "csv"
    with pytest.raises(OutputError, match="format 'xml': expected one of csv, npz, json"):
        format_of(Path("mod.csv"), MAP_FORMATS, override="xml")


def test_a_new_file_in_a_new_folder_may_be_written(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "mod.csv"
    assert check_output(target) == target
    assert target.parent.is_dir() and list(target.parent.iterdir()) == []  # the probe is gone


def test_a_read_only_file_is_refused_and_left_as_it_was(tmp_path: Path) -> None:
    target = tmp_path / "mod.csv"
    target.write_text("precious")
    target.chmod(0o444)
    with pytest.raises(OutputError, match=r"mod\.csv is read-only and is not replaced"):
        check_output(target)
    assert target.read_text() == "precious"
    assert stat.S_IMODE(target.stat().st_mode) == 0o444


def test_a_folder_is_not_a_file_name(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="is a folder; give a file name"):
        check_output(tmp_path)


def test_a_folder_that_cannot_be_written_is_refused(tmp_path: Path) -> None:
    blocker = tmp_path / "plain-file"
    blocker.write_text("")
    with pytest.raises(OutputError, match=r"cannot write .*plain-file/mod.csv: the folder"):
        check_output(blocker / "mod.csv")  # its "folder" is a file
    # /sys refuses new files even to root, so this holds whoever runs the tests.
    with pytest.raises(OutputError, match=r"the folder /sys cannot be written"):
        check_output(Path("/sys/egonemo-test.csv"))


def test_a_replaced_file_keeps_its_permission_bits(tmp_path: Path) -> None:
    target = tmp_path / "mod.csv"
    target.write_text("old")
    target.chmod(0o640)
    atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new" and stat.S_IMODE(target.stat().st_mode) == 0o640
    fresh = tmp_path / "fresh.csv"
    atomic_write_bytes(fresh, b"x")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o666 & ~umask
