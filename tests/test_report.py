"""``desmrta report``: the statistics, the figures' timelines, and the one HTML page."""

from __future__ import annotations

import base64
import csv
import html
import json
import re
import struct
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result
from desmrta_builtins.metrics import PaperMetrics

from desmrta.cli.main import cli

#: every value the built-in metric reports (the report tabulates each)
PAPER = PaperMetrics.names

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "tests" / "data" / "studies" / "arena-small.toml"
R1 = ROOT / "worlds" / "arena-r1" / "r-i.toml"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


def png_size(data: bytes) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk (which must come first)."""
    assert data[:8] == PNG_SIGNATURE
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def embedded_pngs(page: str) -> list[bytes]:
    srcs = re.findall(r"<img\b[^>]*\bsrc='([^']*)'", page)
    assert srcs and len(srcs) == page.count("<img")
    out = []
    for src in srcs:
        assert src.startswith("data:image/png;base64,"), src[:40]
        out.append(base64.b64decode(src.split(",", 1)[1], validate=True))
    return out


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The small study, run, and its report written with ``--out``."""
    base = tmp_path_factory.mktemp("report")
    out, rep = base / "study", base / "rep"
    result = invoke("study", "run", SMALL, "--out", out, "--jobs", "2")
    assert result.exit_code == 0, result.output
    result = invoke("report", out, "--out", rep)
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert f"report written to {rep / 'index.html'}" in result.stderr
    return out, rep


HOSTILE = "<script>alert(1)</script>"
HOSTILE_STUDY = "<img src=x onerror=alert(2)>"


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """R-I renamed ``<script>alert(1)</script>`` in a study named like an image tag, under
    the paper's four codes (2 runs each)."""
    base = tmp_path_factory.mktemp("hostile")
    scenario = base / "r-i.toml"
    text = R1.read_text(encoding="utf-8").replace('name = "R-I"', f"name = {json.dumps(HOSTILE)}")
    scenario.write_text(text.replace('world = "."', f"world = {json.dumps(str(R1.parent))}"))
    study_file = base / "hostile.toml"
    study_file.write_text(
        f"name = {json.dumps(HOSTILE_STUDY)}\nscenarios = [{json.dumps(str(scenario))}]\n"
        'strategies = ["non-adaptive", "arbr"]\nperceptions = ["global", "conic"]\nruns = 2\n'
        "seed = 7\n",
        encoding="utf-8",
    )
    out = base / "study"
    result = invoke("study", "run", study_file, "--out", out, "--jobs", "2")
    assert result.exit_code == 0, result.output
    result = invoke("report", out, "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)  # one object, nothing else on stdout
    assert summary["report"] == str(out / "report" / "index.html")
    return out, out / "report"


# --- the small end-to-end study -----------------------------------------------------------


def test_the_report_writes_every_file(study: tuple[Path, Path]) -> None:
    out, rep = study
    for name, at_least in [
        ("index.html", 20_000),
        ("table.md", 300),
        ("table.csv", 200),
        ("comparisons.md", 300),
        ("comparisons.csv", 100),
        ("runs.csv", 300),
    ]:
        assert (rep / name).stat().st_size >= at_least, name
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    cells = sorted({r["run_id"] for r in rows if r["run"] == 0})
    stems = {"box-0", "map-0"} | {f"risk-{c}" for c in cells}
    expected = {f"{stem}.{ext}" for stem in stems for ext in ("png", "svg")}
    assert {p.name for p in (rep / "img").iterdir()} == expected
    for png in (rep / "img").glob("*.png"):
        w, h = png_size(png.read_bytes())
        assert w > 300 and h > 100 and png.stat().st_size > 5_000, png.name
    for svg in (rep / "img").glob("*.svg"):
        text = svg.read_text(encoding="utf-8")
        assert text.lstrip().startswith("<?xml") and "<svg" in text and "</svg>" in text
        assert "<dc:date>" not in text  # the same study gives the same file


def test_report_json_is_one_object_listing_what_it_wrote(study: tuple[Path, Path]) -> None:
    out, rep = study
    result = invoke("report", out, "--out", rep, "--json")
    assert result.exit_code == 0, result.output
    assert result.stderr == ""
    summary = json.loads(result.stdout)
    assert result.stdout.count("\n") == 1
    assert summary["report"] == str(rep / "index.html") and summary["study"] == "arena-small"
    assert (summary["runs"], summary["ok"], summary["failed"]) == (4, 4, 0)
    assert summary["configurations"] == 1 and summary["comparisons"] == len(PAPER)
    on_disk = sorted(str(p.relative_to(rep)) for p in rep.rglob("*") if p.is_file())
    assert summary["files"] == on_disk


def test_metric_names_and_units_label_the_tables(study: tuple[Path, Path]) -> None:
    _, rep = study
    with (rep / "table.csv").open(newline="") as fh:
        head = next(csv.reader(fh))
    assert "M1 total distance travelled [m] median" in head
    assert "M2 mission time [s] mean" in head
    assert "M3 max accumulated social cost median" in head  # no unit: a sum of costs
    md = (rep / "table.md").read_text()
    assert "| M5 min distance to a person [m] median / mean |" in md
    with (rep / "runs.csv").open(newline="") as fh:
        runs = list(csv.DictReader(fh))
    assert len(runs) == 4 and runs[0]["M1 total distance travelled [m]"]
    assert runs[0]["counters.active_coordinations"] != ""
    with (rep / "comparisons.csv").open(newline="") as fh:
        comps = list(csv.DictReader(fh))
    assert [(c["metric"], c["unit"]) for c in comps][:2] == [("M1", "m"), ("M2", "s")]


def test_the_tables_hold_median_and_mean_per_code(study: tuple[Path, Path]) -> None:
    out, rep = study
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    with (rep / "table.csv").open(newline="") as fh:
        table_rows = list(csv.DictReader(fh))
    assert [(r["scenario"], r["code"], r["runs"]) for r in table_rows] == [
        ("R-I", "NG", "2"),
        ("R-I", "AG", "2"),
    ]
    labels = {m: next(k for k in table_rows[0] if k.startswith(f"{m} ")).rsplit(" ", 1)[0]
              for m in PAPER}  # fmt: skip
    for t in table_rows:
        strategy = {"NG": "non-adaptive", "AG": "arbr"}[t["code"]]
        for m in PAPER:
            vals = [r["metrics"][m] for r in rows if r["strategy"] == strategy]
            assert float(t[f"{labels[m]} median"]) == pytest.approx(np.median(vals))
            assert float(t[f"{labels[m]} mean"]) == pytest.approx(np.mean(vals))
    md = (rep / "table.md").read_text()
    assert "| R-I | – | NG | 2 | 2 |" in md and "| R-I | – | AG | 2 | 2 |" in md
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["study_hash"] in md  # the tables say where they come from
    with (rep / "comparisons.csv").open(newline="") as fh:
        comps = list(csv.DictReader(fh))
    assert [(c["a"], c["b"], c["metric"]) for c in comps] == [("NG", "AG", m) for m in PAPER]
    assert all(c["pairs"] == "2" and c["note"] for c in comps)  # 2 pairs: always flagged


def test_the_html_is_self_contained_and_says_how_to_rerun(study: tuple[Path, Path]) -> None:
    out, rep = study
    page = (rep / "index.html").read_text(encoding="utf-8")
    manifest = json.loads((out / "manifest.json").read_text())
    assert not re.search(r"https?://", page)  # opens offline
    assert not re.search(r"""\bsrc=['"](?!data:)""", page)  # every image is embedded
    # links go to the page's own sections or to the files the report wrote beside it
    for href in re.findall(r"""\bhref=['"]([^'"]*)['"]""", page):
        if href.startswith("#"):
            assert f"id='{href[1:]}'" in page, href
        else:
            assert (rep / href).is_file(), href
    pngs = embedded_pngs(page)
    assert len(pngs) == len(list((rep / "img").glob("*.png")))
    assert all(min(png_size(p)) > 0 for p in pngs)
    assert manifest["study_hash"] in page and str(SMALL) in page
    assert f"desmrta study run {SMALL} --out NEW_DIR &amp;&amp; desmrta report NEW_DIR" in page
    assert f"desmrta {manifest['desmrta_version']}" in page
    assert f"numpy {manifest['numpy']}" in page and f"Python {manifest['python']}" in page
    assert "root seed 2019" in page
    seeds = {r["seed"] for r in map(json.loads, (out / "runs.jsonl").read_text().splitlines())}
    assert all(str(s) in page for s in seeds)
    # the order a reader reads: contents, Table II, comparisons, figures, runs, provenance
    order = [
        "<nav id='contents'>",
        "<h2>Table II layout",
        "<h2>Paired comparisons",
        "<h2>Paths and task timelines",
        "<h2>Metrics per code",
        "<h2>Risk over time",
        "<h2>Every run and the report",
        "<h2>Provenance",
    ]
    at = [page.index(marker) for marker in order]
    assert at == sorted(at) and all(page.count(m) == 1 for m in order)
    for name in ("table.md", "table.csv", "comparisons.md", "comparisons.csv", "runs.csv"):
        assert f"<a href='{name}'>" in page
    assert page.count("SVG</a>") == len(pngs)


def test_comparisons_are_grouped_and_identical_rows_folded(hostile: tuple[Path, Path]) -> None:
    _, rep = hostile
    page = (rep / "index.html").read_text(encoding="utf-8")
    section = page[page.index("<h2>Paired comparisons") : page.index("<h2>Paths and task")]
    assert section.count("<h3 id='comparisons-0'>&lt;script&gt;") == 1
    assert section.count("<h3") == 1  # one configuration, its four pairs under it
    pairs = re.findall(r"<h4>(.*?)</h4>", section)
    assert pairs == ["NL − NG", "AG − NG", "AL − NL", "AL − AG"]
    head = re.search(r"<table><tr>(.*?)</tr>", section)
    assert head is not None
    for column in ("median diff (HL) [95 % CI]", "Cliff&#x27;s δ", "Wilcoxon p", "Holm p"):
        assert column in head.group(1), column
    assert "Wilcoxon signed-rank test" in section and "Holm" in section
    md = (rep / "comparisons.md").read_text()
    with (rep / "comparisons.csv").open(newline="") as fh:
        comps = list(csv.DictReader(fh))
    same = [c for c in comps if c["note"] == "identical in every pair"]
    differ = [c for c in comps if c["note"] != "identical in every pair"]
    assert same and differ  # R-I: some metrics are the same under two codes, some are not
    rows_shown = section.count("<tr>") - section.count("<table>")  # minus the headers
    assert rows_shown == len(differ)  # one row per metric that differs, the rest folded
    folded = re.findall(r"Identical in every pair: (.*?)\.</p>", section)
    assert sum(len(f.split(", ")) for f in folded) == len(same)
    assert "Identical in every pair: " in md


def test_the_report_escapes_every_user_string(hostile: tuple[Path, Path]) -> None:
    _, rep = hostile
    page = (rep / "index.html").read_text(encoding="utf-8")
    assert HOSTILE not in page and HOSTILE_STUDY not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&lt;img src=x onerror=alert(2)&gt;" in page
    assert "<script" not in page and "onerror=" not in page.replace("onerror=alert(2)&gt;", "")
    md = (rep / "table.md").read_text()
    assert f"| {HOSTILE} |" in md  # Markdown keeps the name as written


# --- headless Chromium --------------------------------------------------------------------


CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1200,3000",
]
PROBE = """<script>
window.addEventListener('load', () => {
  document.body.setAttribute('data-images', [...document.images].map(i => {
    const r = i.getBoundingClientRect();
    return [i.complete ? 1 : 0, i.naturalWidth, i.naturalHeight,
            r.left, r.top, r.right, r.bottom].map(Math.round).join(':');
  }).join(' '));
  const text = e => e.textContent;
  document.body.setAttribute('data-probe', JSON.stringify({
    h1: text(document.querySelector('h1')),
    toc: [...document.querySelectorAll('nav#contents a')].map(text),
    tocTargets: [...document.querySelectorAll('nav#contents a')].map(
      a => document.getElementById(a.getAttribute('href').slice(1)) !== null),
    firstTable: [...document.querySelector('table').querySelectorAll('th')].map(text),
    firstTableSection: document.querySelector('table').closest('section').id,
    comparisonHead: [...document.querySelectorAll('#comparisons table th')].map(text),
    comparisonCells: [...document.querySelectorAll('#comparisons table td')].map(text),
    figures: [...document.querySelectorAll('figure')].map(f => [
      f.closest('section').querySelector('h2').textContent, f.querySelector('img').alt,
      f.querySelector('img').naturalWidth, f.querySelector('a').getAttribute('href')]),
    links: [...document.querySelectorAll('a[href]')].map(a => a.getAttribute('href')),
    scripts: document.querySelectorAll('script').length,
    images: document.querySelectorAll('img').length,
  }));
});
</script>"""


def chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    profile = tmp_path / f"profile-{len(list(tmp_path.glob('profile-*')))}"
    return subprocess.run(
        [str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def probe_page(page: Path, tmp_path: Path) -> tuple[dict[str, Any], list[tuple[int, ...]]]:
    """What headless Chromium sees of ``page``: a copy beside it (so its relative links
    resolve) with :data:`PROBE` appended, its DOM dumped once the page has loaded."""
    probe = page.with_name("probe.html")
    probe.write_text(page.read_text(encoding="utf-8") + PROBE, encoding="utf-8")
    try:
        dom = chromium(tmp_path, "--virtual-time-budget=10000", "--dump-dom", probe.as_uri())
    finally:
        probe.unlink()
    assert dom.returncode == 0, dom.stderr[-2000:]
    found = re.search(r'data-probe="([^"]*)"', dom.stdout)
    images = re.search(r'data-images="([^"]*)"', dom.stdout)
    assert found and images, dom.stdout[-2000:]
    boxes = [tuple(int(x) for x in item.split(":")) for item in images.group(1).split()]
    return json.loads(html.unescape(found.group(1))), boxes


needs_chromium = pytest.mark.skipif(
    not CHROMIUM.exists(), reason="needs headless Chromium at /usr/bin/chromium (apt chromium)"
)


@needs_chromium
def test_the_html_renders_in_headless_chromium(study: tuple[Path, Path], tmp_path: Path) -> None:
    import matplotlib.image

    _, rep = study
    page = rep / "index.html"
    # every image decodes in the browser
    _, images = probe_page(page, tmp_path)
    assert len(images) == len(embedded_pngs(page.read_text(encoding="utf-8")))
    for complete, width, height, *_ in images:
        assert complete == 1 and width > 0 and height > 0

    shot = tmp_path / "shot.png"
    run = chromium(tmp_path, f"--screenshot={shot}", page.as_uri())
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.shape[:2] == (3000, 1200)
    assert pixels.std() > 0.05  # not a blank page
    visible = [b for b in images if b[4] < 3000 - 50]
    assert visible
    for _, _, _, left, top, right, bottom in visible:
        region = pixels[max(top, 0) : min(bottom, 3000), max(left, 0) : min(right, 1200)]
        dark = (region.min(axis=2) < 0.8).mean()
        assert dark > 0.01, (left, top, right, bottom)  # the figure was drawn there


@needs_chromium
def test_a_hostile_study_reads_right_in_headless_chromium(
    hostile: tuple[Path, Path], tmp_path: Path
) -> None:
    """The issue's acceptance test: contents, named metrics with units in the first table,
    the map figure, the per-run CSV link, effect sizes and Holm p-values, the SVG files,
    and the hostile names as text (the only script in the DOM is the probe's own)."""
    _, rep = hostile
    seen, _ = probe_page(rep / "index.html", tmp_path)
    assert seen["scripts"] == 1  # the probe; none from the scenario or study name
    assert seen["h1"] == f"Study {HOSTILE_STUDY}"  # shown as text, not parsed
    assert seen["images"] == len(seen["figures"])  # no <img> from the study's name
    assert seen["toc"][:2] == [
        "Table II layout (median / mean)",
        "Paired comparisons (B − A, same seeds)",
    ]
    assert all(seen["tocTargets"]) and "Provenance" in seen["toc"]
    assert seen["firstTableSection"] == "table-ii"
    assert "M1 total distance travelled [m] median / mean" in seen["firstTable"]
    assert "M2 mission time [s] median / mean" in seen["firstTable"]
    cells = seen["comparisonCells"]
    for column in ("median diff (HL) [95 % CI]", "Cliff's δ", "Wilcoxon p", "Holm p"):
        assert column in seen["comparisonHead"], column
    assert any(re.fullmatch(r"[+−-]\d\.\d\d \((negligible|small|medium|large)\)", c) for c in cells)
    maps = [f for f in seen["figures"] if f[0].startswith("Paths and task timelines")]
    assert len(maps) == 1 and maps[0][1] == HOSTILE and maps[0][2] > 300
    assert "runs.csv" in seen["links"] and (rep / "runs.csv").is_file()
    svgs = [f[3] for f in seen["figures"]]
    assert svgs and all(s.endswith(".svg") and (rep / s).is_file() for s in svgs)
    assert {Path(s).name for s in svgs} == {p.name for p in (rep / "img").glob("*.svg")}


# --- a journal with failures --------------------------------------------------------------


def row(
    strategy: str,
    perception: str,
    run: int,
    metrics: dict[str, float | None] | None = None,
    *,
    scenario: str | None = "S",
    status: str = "ok",
    params: dict[str, Any] | None = None,
    finished: bool = True,
) -> dict[str, Any]:
    cell = f"{scenario}/{strategy}/{perception}/{params}"
    return {
        "run_id": f"{cell}-{run}",
        "index": run,
        "cell": cell,
        "run": run,
        "params": params or {},
        "scenario": scenario,
        "strategy": strategy,
        "perception": perception,
        "seed": 100 + run,
        "finished": finished,
        "metrics": metrics,
        "status": status,
        "error": None if status == "ok" else "Traceback …\nRuntimeError: boom",
    }


def metrics(m1: float, **rest: float | None) -> dict[str, float | None]:
    out: dict[str, float | None] = dict.fromkeys(PAPER, 1.0)
    out["M1"] = m1
    out.update(rest)
    return out


def test_a_report_of_a_journal_with_failed_runs(tmp_path: Path) -> None:
    src = tmp_path / "study"
    src.mkdir()
    manifest = {"study_name": "synthetic", "study_file": "s.toml", "study_hash": "abc123"}
    (src / "manifest.json").write_text(json.dumps({**manifest, "root_seed": 3}))
    rows = [row("non-adaptive", "global", r, metrics(10.0 + r)) for r in range(3)]
    rows += [row("arbr", "global", r, metrics(11.0 + r)) for r in range(2)]
    failed = row("arbr", "global", 2, scenario=None, status="error")
    rows.append(failed)
    (src / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    result = invoke("report", src)
    assert result.exit_code == 0, result.output
    rep = src / "report"
    # no "None" scenario, and no map: the synthetic journal kept no traces
    assert sorted(p.name for p in (rep / "img").iterdir()) == ["box-0.png", "box-0.svg"]
    page = (rep / "index.html").read_text()
    assert "Failed runs" in page and failed["run_id"] in page and "RuntimeError: boom" in page
    with (rep / "table.csv").open(newline="") as fh:
        assert [(r["code"], r["runs"]) for r in csv.DictReader(fh)] == [("NG", "3"), ("AG", "2")]


@pytest.mark.parametrize("kind", ["no-manifest", "no-rows"])
def test_a_report_of_no_study_is_a_user_error(tmp_path: Path, kind: str) -> None:
    if kind == "no-rows":
        (tmp_path / "manifest.json").write_text("{}")
    result = invoke("report", tmp_path)
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert ("no manifest.json" if kind == "no-manifest" else "no finished runs") in result.stderr
    assert not (tmp_path / "report").exists()


# --- statistics ---------------------------------------------------------------------------
