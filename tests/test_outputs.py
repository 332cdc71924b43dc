"""desmrta.outputs: every output follows the user's umask, and a failed write leaves nothing."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner

from desmrta.cli.main import cli
from desmrta.outputs import atomic_path, file_mode, write_atomic

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "data" / "tiny" / "ok.toml"


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture(params=[0o022, 0o027])
def umask(request: pytest.FixtureRequest) -> Iterator[int]:
    """Run the test under each umask (restored after): 0644 and 0640 files."""
    old = os.umask(request.param)
    try:
        yield int(request.param)
    finally:
        os.umask(old)


def test_file_mode_is_what_open_gives(umask: int, tmp_path: Path) -> None:
    (tmp_path / "plain").write_text("x")
    assert file_mode() == mode(tmp_path / "plain") == 0o666 & ~umask
    assert os.umask(umask) == umask  # reading the umask left it as it was


def test_an_atomic_write_has_the_umask_mode(umask: int, tmp_path: Path) -> None:
    write_atomic(tmp_path / "a.txt", "text")
    write_atomic(tmp_path / "b.bin", b"\x00")
    assert mode(tmp_path / "a.txt") == mode(tmp_path / "b.bin") == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


def test_a_failed_write_leaves_neither_file_nor_temporary(tmp_path: Path) -> None:
    (tmp_path / "keep.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "keep.txt") as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]
    assert (tmp_path / "keep.txt").read_text() == "old"


def test_run_out_and_world_show_png_follow_the_umask(umask: int, tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = CliRunner().invoke(cli, ["run", str(TINY), "--out", str(out)])
    assert result.exit_code == 0, result.output
    png = tmp_path / "map.png"
    result = CliRunner().invoke(cli, ["world", "show", str(TINY.parent), "--png", str(png)])
    assert result.exit_code == 0, result.output
    expected = 0o666 & ~umask
    for path in (out / "run.json", out / "trace.jsonl", png):
        assert mode(path) == expected, f"{path.name}: {oct(mode(path))}, expected {oct(expected)}"
    assert sorted(p.name for p in out.iterdir()) == ["run.json", "trace.jsonl"]


def test_a_real_process_under_umask_077_writes_private_files(tmp_path: Path) -> None:
    """The umask of the shell that starts desmrta decides (here 077: 0600, not 0644)."""
    out = tmp_path / "run"
    code = (
        "import os, sys; os.umask(0o077); from desmrta.cli.main import main; "
        "sys.argv = ['desmrta', 'run', sys.argv[1], '--out', sys.argv[2]]; main()"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(TINY), str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert mode(out / "run.json") == mode(out / "trace.jsonl") == 0o600


def test_world_show_png_onto_a_folder_is_a_user_error(tmp_path: Path) -> None:
    target = tmp_path / "map.png"
    target.mkdir()  # the rename onto a folder fails, after the image was drawn
    result = CliRunner().invoke(cli, ["world", "show", str(TINY.parent), "--png", str(target)])
    assert result.exit_code == 2, result.output
    assert f"error: {target}: --png: cannot write: Is a directory" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.png"]  # no temporary left
    assert list(target.iterdir()) == []


def test_an_exported_recording_follows_the_umask(umask: int, tmp_path: Path) -> None:
    from desmrta.people.recorded import export_csv, read_eth_ucy

    eth = ROOT / "tests" / "data" / "eth-ucy" / "eth-excerpt.txt"
    export_csv(read_eth_ucy(eth), tmp_path / "eth.csv")
    assert mode(tmp_path / "eth.csv") == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["eth.csv"]
