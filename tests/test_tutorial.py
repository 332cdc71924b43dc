"""The plugin tutorial in docs/plugins.md: its files are the example package's, its plugins
conform, and its commands install them, list them and finish R-II.

The install runs in a throwaway virtual environment that sees this interpreter's packages
(desmrta included) through a ``.pth`` file, so nothing is installed where other tests, or
other test runs, would see it.
"""

from __future__ import annotations

import importlib.metadata as md
import importlib.util
import json
import re
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path
from typing import Any

import pytest

from desmrta.plugins import ENTRY_POINT_GROUP, build_registries
from desmrta.testing import check_all

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "plugins.md"
EXAMPLE = ROOT / "examples" / "desmrta-example-plugin"
DIST = "desmrta-example-plugin"
SECTIONS = (
    "## Tutorial: a strategy and a perception model from an empty folder",
    "## Tutorial: write a market strategy",
)
FILE_BLOCK = re.compile(r"```[a-z]*\n# file: (?P<path>\S+)\n(?P<body>.*?)```", re.DOTALL)
COMMANDS = re.compile(
    r"<!-- tutorial-commands -->\n```\n(?P<body>.*?)```\n<!-- /tutorial-commands -->", re.DOTALL
)


def tutorial() -> str:
    """The tutorials' text: the example package's files, then the market strategy's."""
    text = DOC.read_text(encoding="utf-8")
    parts = []
    for section in SECTIONS:
        assert section in text, f"docs/plugins.md has no section {section!r}"
        parts.append(text.split(section, 1)[1].split("\n## ", 1)[0])
    return "\n".join(parts)


def tutorial_files() -> dict[str, str]:
    """The tutorial's files by path, as the ``# file:`` blocks give them."""
    files = {}
    for m in FILE_BLOCK.finditer(tutorial()):
        assert m["path"] not in files, f"two blocks for {m['path']}"
        files[m["path"]] = f"# file: {m['path']}\n{m['body']}"
    return files


def write_tutorial(folder: Path) -> Path:
    for rel, text in tutorial_files().items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return folder


def example_files() -> set[str]:
    skip = {"README.md"}
    return {
        p.relative_to(EXAMPLE).as_posix()
        for p in EXAMPLE.rglob("*")
        if p.is_file()
        and p.name not in skip
        and not any(
            part.startswith(".") or part.endswith((".egg-info", "__pycache__"))
            for part in p.relative_to(EXAMPLE).parts
        )
    }


def test_the_tutorial_files_are_the_example_package() -> None:
    files = tutorial_files()
    assert set(files) == example_files()
    for rel, text in files.items():
        assert text == (EXAMPLE / rel).read_text(encoding="utf-8"), (
            f"docs/plugins.md's block for {rel} differs from examples/desmrta-example-plugin/{rel}"
        )


def test_the_tutorial_plugins_conform_in_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = write_tutorial(tmp_path)
    project = tomllib.loads((folder / "pyproject.toml").read_text(encoding="utf-8"))
    assert project["project"]["name"] == DIST
    points = project["project"]["entry-points"]["desmrta"]
    plugins: list[tuple[str, object]] = []
    for name, target in sorted(points.items()):
        path = folder / (target.replace(".", "/") + ".py")
        assert path.exists(), f"entry point {name} = {target!r}: no {path.name} in the tutorial"
        module_name = f"tutorial_{target.replace('.', '_')}"
        spec = importlib.util.spec_from_file_location(module_name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        monkeypatch.setitem(sys.modules, module_name, module)  # dataclasses look it up
        spec.loader.exec_module(module)
        plugins.append((name, module))
    # the built-ins only: an installed copy of the example would clash with this one
    builtins = [
        ep
        for ep in md.entry_points(group=ENTRY_POINT_GROUP)
        if ep.dist is not None and ep.dist.name == "desmrta"
    ]
    monkeypatch.setattr(md, "entry_points", lambda *, group: builtins)
    regs = build_registries(extra=plugins)
    assert regs.failures == []
    assert check_all(regs, distribution="(in-process)") == [
        "strategies:nearest-first",
        "strategies:threshold",
        "perception:ring",
    ]


def tutorial_commands() -> list[str]:
    """Every tutorial's commands, in order (each tutorial has one block)."""
    blocks = COMMANDS.findall(tutorial())
    assert len(blocks) == len(SECTIONS), "each tutorial needs one <!-- tutorial-commands --> block"
    return [line for body in blocks for line in body.splitlines() if line.strip()]


def throwaway_venv(where: Path) -> Path:
    """A venv that sees this interpreter's site-packages (desmrta, its dependencies, pytest)."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(where)], check=True)
    python = where / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    ours = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    # addsitedir (not a bare path) so the .pth files there, desmrta's editable install among
    # them, are processed too
    lines = "".join(f"import site; site.addsitedir({p!r})\n" for p in ours)
    Path(site, "_desmrta_parent.pth").write_text(lines, encoding="utf-8")
    return python


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"{' '.join(args)}:\n{result.stdout}\n{result.stderr}"
    return result


def test_the_tutorial_commands_install_list_and_run_its_plugins(tmp_path: Path) -> None:
    folder = write_tutorial(tmp_path / DIST)
    python = throwaway_venv(tmp_path / "venv")
    done: list[str] = []
    for command in tutorial_commands():
        if command == "pip install -e .":
            # no index and no build isolation: everything it needs is already visible
            run(
                [
                    sys.executable,
                    "-m",
                    "pip",
                    "--python",
                    str(python),
                    "install",
                    "-q",
                    "--no-deps",
                    "--no-build-isolation",
                    "-e",
                    str(folder),
                ],
                cwd=folder,
            )
        elif command == "desmrta plugins":
            out = run([str(python), "-m", "desmrta", "plugins"], cwd=folder).stdout
            assert re.search(rf"nearest-first +{DIST} 0\.1\.0 \(example-strategies\)", out), out
            assert re.search(rf"ring +{DIST} 0\.1\.0 \(example-perception\)", out), out
            data = json.loads(
                run([str(python), "-m", "desmrta", "plugins", "--json"], folder).stdout
            )
            assert data["failed"] == []
            listed = {
                (kind, e["name"]): e["distribution"]
                for kind, entries in data["plugins"].items()
                for e in entries
            }
            assert listed[("strategies", "nearest-first")] == DIST
            assert listed[("perception", "ring")] == DIST
        elif command.startswith("desmrta run "):
            args = command.split()[1:]
            record: dict[str, Any] = json.loads(
                run([str(python), "-m", "desmrta", *args], cwd=ROOT).stdout
            )
            assert record["strategy"] == args[args.index("--strategy") + 1]
            if "--perception" in args:
                assert record["perception"] == args[args.index("--perception") + 1]
            assert record["finished"] and all(t["done"] for t in record["tasks"])
            assert all(
                v == (k not in ("deadlock", "livelock")) for k, v in record["invariants"].items()
            )
        elif command in ("pip install pytest && pytest", "pytest"):
            # pytest is visible already; run the tutorial's own tests inside the venv
            result = run([str(python), "-m", "pytest", "-q", "-p", "no:cacheprovider"], folder)
            assert " passed" in result.stdout
        else:
            pytest.fail(f"the tutorial's command {command!r} is not one this test can run")
        done.append(command)
    assert done == tutorial_commands() and len(done) == 7
