"""``desmrta report``: the statistics, the figures' timelines, and the one HTML page."""

from __future__ import annotations

import base64
import csv
import html
import json
import re
import shutil
import struct
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result
from desmrta_builtins.metrics import PaperMetrics
from scipy.stats import wilcoxon

from desmrta.cli.main import cli
from desmrta.report.figures import task_segments
from desmrta.report.stats import METRICS, MIN_PAIRS, paired, table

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


def test_table_gives_median_and_mean_per_code_in_the_papers_order() -> None:
    rows = [row("arbr", "conic", r, metrics(v)) for r, v in enumerate([1.0, 2.0, 3.0, 10.0])]
    rows += [row("non-adaptive", "global", r, metrics(5.0, M5=None)) for r in range(3)]
    rows.append(row("non-adaptive", "global", 3, metrics(7.0, M5=None), finished=False))
    rows.append(row("arbr", "conic", 9, status="error"))
    rows.append(row("greedy", "global", 0, metrics(2.0), params={"comms.loss": 0.1}))
    t = table(rows)
    assert [(r.code, r.params, r.n, r.finished) for r in t] == [
        ("NG", "", 4, 3),
        ("AL", "", 4, 4),  # the failed run is not counted
        ("greedy/global", "comms.loss=0.1", 1, 1),
    ]
    ng, al, _ = t
    assert (al.median["M1"], al.mean["M1"]) == (2.5, 4.0)
    assert (ng.median["M1"], ng.mean["M1"]) == (5.0, 5.5)
    assert ng.median["M5"] is None and ng.mean["M5"] is None  # no run had a value


def test_paired_differences_with_bootstrap_ci_and_wilcoxon() -> None:
    a = [10.0, 12.0, 11.0, 15.0, 9.0, 14.0, 13.0, 10.5]
    d = [1.5, -0.5, 2.0, 3.0, 0.75, 1.25, 2.5, -1.0]
    rows = [row("non-adaptive", "global", r, metrics(v)) for r, v in enumerate(a)]
    rows += [
        row("arbr", "global", r, metrics(v + x)) for r, (v, x) in enumerate(zip(a, d, strict=True))
    ]
    rows.append(row("arbr", "global", 99, metrics(1000.0)))  # unpaired: ignored
    comps = {c.metric: c for c in paired(rows, seed=1)}
    c = comps["M1"]
    assert (c.a, c.b, c.n) == ("NG", "AG", 8)  # B − A with the paper's baseline as A
    assert c.mean_diff == pytest.approx(np.mean(d))
    assert c.ci_low is not None and c.ci_high is not None
    assert c.ci_low < c.mean_diff < c.ci_high
    assert c.ci_high - c.ci_low < 4 * np.std(d) / np.sqrt(len(d)) * 1.96
    assert c.p_value == pytest.approx(wilcoxon(d).pvalue)
    assert c.note == ""
    assert paired(rows, seed=1) == paired(rows, seed=1)  # the bootstrap is seeded
    m2 = comps["M2"]  # 1.0 everywhere
    assert (m2.mean_diff, m2.ci_low, m2.ci_high, m2.p_value) == (0.0, 0.0, 0.0, None)
    assert m2.note == "identical in every pair"


def test_constant_differences_have_a_point_ci() -> None:
    rows = [row("non-adaptive", "global", r, metrics(1.0)) for r in range(7)]
    rows += [row("non-adaptive", "conic", r, metrics(3.0)) for r in range(7)]
    c = next(c for c in paired(rows) if c.metric == "M1")
    assert (c.a, c.b, c.mean_diff, c.ci_low, c.ci_high) == ("NG", "NL", 2.0, 2.0, 2.0)
    assert c.p_value is not None and c.p_value < 0.05 and c.note == ""


def test_too_few_pairs_are_flagged() -> None:
    n = MIN_PAIRS - 1
    rows = [row("non-adaptive", "global", r, metrics(1.0)) for r in range(n)]
    rows += [row("arbr", "global", r, metrics(2.0 + r)) for r in range(n)]
    c = next(c for c in paired(rows) if c.metric == "M1")
    assert c.n == n and c.note == f"only {n} pairs: p-value not meaningful"
    # enough pairs, but most of them equal: the signed-rank test sees only the others
    rows = [row("non-adaptive", "global", r, metrics(1.0)) for r in range(10)]
    rows += [row("arbr", "global", r, metrics(1.0 + (r < 2))) for r in range(10)]
    c = next(c for c in paired(rows) if c.metric == "M1")
    assert c.note == "only 2 of 10 pairs differ: p-value not meaningful"


def test_only_codes_that_differ_in_one_factor_are_compared() -> None:
    rows = [
        row(s, p, r, metrics(float(r + i)))
        for i, (s, p) in enumerate(
            [("non-adaptive", "global"), ("non-adaptive", "conic"), ("arbr", "global"),
             ("arbr", "conic")]
        )
        for r in range(3)
    ]  # fmt: skip
    pairs = sorted({(c.a, c.b) for c in paired(rows)})
    assert pairs == [("AG", "AL"), ("NG", "AG"), ("NG", "NL"), ("NL", "AL")]
    assert len(paired(rows)) == 4 * len(METRICS)  # paired's default: M1–M5


def test_a_cell_without_a_scoped_grid_key_is_compared_with_each_of_its_values() -> None:
    # params.arbr.gamma_min scoped to arbr: N cells have no gamma, A cells one each
    rows = []
    for r in range(3):
        for p in ("global", "conic"):
            rows.append(row("non-adaptive", p, r, metrics(10.0 + r), params={"loss": 0.1}))
            for g in (1.0, 2.0):
                arbr = {"loss": 0.1, "params.arbr.gamma_min": g}
                rows.append(row("arbr", p, r, metrics(10.0 + r + g), params=arbr))
        # another loss value is another configuration: never compared with loss 0.1
        rows.append(row("arbr", "global", r, metrics(0.0), params={"loss": 0.2, "g": 1}))
    got = sorted({(c.params, c.a, c.b) for c in paired(rows)})
    assert got == [
        ("loss=0.1", "NG", "NL"),
        ("loss=0.1,params.arbr.gamma_min=1.0", "AG", "AL"),
        ("loss=0.1,params.arbr.gamma_min=1.0", "NG", "AG"),
        ("loss=0.1,params.arbr.gamma_min=1.0", "NL", "AL"),
        ("loss=0.1,params.arbr.gamma_min=2.0", "AG", "AL"),
        ("loss=0.1,params.arbr.gamma_min=2.0", "NG", "AG"),
        ("loss=0.1,params.arbr.gamma_min=2.0", "NL", "AL"),
    ]
    ng_ag = [c for c in paired(rows) if (c.a, c.b, c.metric) == ("NG", "AG", "M1")]
    assert [c.mean_diff for c in ng_ag] == [1.0, 2.0]  # each gamma against the same N runs


def test_grid_values_that_are_tables_pair_like_any_other() -> None:
    latency = {"faults.latency": {"kind": "fixed", "value": 0.1}}
    rows = [row(s, "global", r, metrics(r + (s == "arbr")), params=latency) for r in range(3)
            for s in ("non-adaptive", "arbr")]  # fmt: skip
    [c] = [c for c in paired(rows) if c.metric == "M1"]
    assert (c.a, c.b, c.mean_diff) == ("NG", "AG", 1.0)


# --- timelines ----------------------------------------------------------------------------


def test_task_segments_split_driving_and_waiting() -> None:
    trace = [
        {"t": 0.0, "kind": "go", "robot": "r1", "task": "T1"},
        {"t": 0.0, "kind": "go", "robot": "r2", "task": "T2"},
        {"t": 0.5, "kind": "poses", "robots": {}, "humans": {}},
        {"t": 2.0, "kind": "stop", "robot": "r1", "task": "T1", "reason": "person"},
        {"t": 5.0, "kind": "resume", "robot": "r1", "task": "T1"},
        {"t": 6.0, "kind": "drop", "robot": "r2", "task": "T2", "reason": "sold"},
        {"t": 7.0, "kind": "go", "robot": "r2", "task": "T1"},
        {"t": 8.0, "kind": "stop", "robot": "r2", "task": "T1"},
        {"t": 9.0, "kind": "go", "robot": "r2", "task": "T3"},  # going on ends the wait
        {"t": 10.0, "kind": "task_done", "robot": "r1", "task": "T1"},
        {"t": 10.5, "kind": "go", "robot": "ghost", "task": "T9"},  # not in the run
        {"t": 11.0, "kind": "stop", "robot": "r2", "task": "T3"},
    ]
    segs, waits = task_segments(trace, ["r1", "r2"], 12.0)
    assert segs == {
        "r1": [(0.0, 10.0, "T1")],
        "r2": [(0.0, 6.0, "T2"), (7.0, 9.0, "T1"), (9.0, 12.0, "T3")],
    }
    assert waits == {"r1": [(2.0, 5.0)], "r2": [(8.0, 9.0), (11.0, 12.0)]}  # to the end


def test_the_small_study_timelines_match_its_records(study: tuple[Path, Path]) -> None:
    out, _ = study
    for trace_file in (out / "traces").iterdir():
        rec = next(
            r
            for r in map(json.loads, (out / "runs.jsonl").read_text().splitlines())
            if r["run_id"] == trace_file.stem
        )
        trace = [json.loads(line) for line in trace_file.read_text().splitlines()]
        robots = [r["id"] for r in rec["robots"]]
        segs, waits = task_segments(trace, robots, rec["sim_time_s"])
        done = {t["id"]: t for t in rec["tasks"]}
        for task in done.values():  # the completer's last segment ends at completion
            last = segs[task["completed_by"]][-1]
            assert last[2] == task["id"] and last[1] == pytest.approx(task["completed_at_s"])
        for r in rec["robots"]:
            waited = sum(t1 - t0 for t0, t1 in waits[r["id"]])
            assert waited == pytest.approx(r["waiting_time_s"], abs=1e-6)


def test_report_needs_no_shared_state(study: tuple[Path, Path], tmp_path: Path) -> None:
    """The study folder alone makes the same report, wherever it is moved."""
    out, rep = study
    moved = tmp_path / "moved"
    shutil.copytree(out, moved, ignore=shutil.ignore_patterns("report"))
    assert invoke("report", moved).exit_code == 0
    assert (moved / "report" / "table.csv").read_bytes() == (rep / "table.csv").read_bytes()
    a = (moved / "report" / "index.html").read_text()
    b = (rep / "index.html").read_text()
    assert embedded_pngs(a) == embedded_pngs(b)  # figures are deterministic


def test_signed_rank_p_equals_scipys_wilcoxon() -> None:
    """The enumerated sign-flip test gives scipy's p-value, ties and zeros included (the
    cases scipy answers by a permutation test) and without them (passed to scipy)."""
    import warnings

    from scipy.stats import wilcoxon

    from desmrta.report.stats import signed_rank_p

    rng = np.random.default_rng(7)
    checked = 0
    # scipy's reference is the slow permutation test (60 ms at 10 pairs): mostly small
    # samples, a few at scipy's limit of 13 pairs and beyond it
    sizes = [int(n) for n in rng.integers(1, 11, size=160)] + [12, 13, 13, 14, 20, 30] * 2
    for trial, n in enumerate(sizes):
        draws = [
            rng.normal(size=n),
            rng.integers(-3, 4, size=n).astype(float),
            np.round(rng.normal(size=n), 1),
            rng.choice([0.0, 1.5, -1.5, 2.0, -0.5], size=n),
        ]
        d = draws[trial % 4]
        if not np.count_nonzero(d):
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = float(wilcoxon(d, zero_method="wilcox").pvalue)
        assert signed_rank_p(d) == pytest.approx(ref, rel=1e-12), d
        checked += 1
    assert checked > 150


# --- effect sizes and multiplicity -----------------------------------------------------------


def test_hodges_lehmann_is_the_median_of_walsh_averages_with_the_signed_rank_interval() -> None:
    from itertools import combinations_with_replacement, product

    from desmrta.report.stats import hodges_lehmann

    d = np.array([1.5, -0.5, 2.0, 3.0, 0.75, 1.25, 2.5, -1.0, 0.1, 4.0])
    walsh = sorted((a + b) / 2 for a, b in combinations_with_replacement(d, 2))
    est, lo, hi, coverage = hodges_lehmann(d)
    assert est == pytest.approx(np.median(walsh))
    # n = 10: P(T ≤ 8) = 25/1024 ≤ 2.5 % < P(T ≤ 9): the 9th smallest and largest of 55
    # (Hollander & Wolfe's table: n = 10, two-sided 95 %, C = 9)
    assert (lo, hi) == (walsh[8], walsh[-9])
    assert coverage == pytest.approx(1 - 2 * 25 / 1024)
    # the exact null distribution by brute force over all 2¹⁰ sign patterns
    sums = [sum(r for r, s in zip(range(1, 11), signs, strict=True) if s)
            for signs in product([0, 1], repeat=10)]  # fmt: skip
    assert sum(t <= 8 for t in sums) == 25
    # five pairs reach no 95 % interval (P(T = 0) = 1/32 > 2.5 %); six do
    assert hodges_lehmann(d[:5])[1:] == (None, None, None)
    six = sorted((a + b) / 2 for a, b in combinations_with_replacement(d[:6], 2))
    assert hodges_lehmann(d[:6])[1:3] == (six[0], six[-1])  # P(T = 0) = 1/64: k = 1


def test_cliffs_delta_counts_dominance_over_all_pairs() -> None:
    from desmrta.report.stats import cliffs_delta, delta_magnitude

    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.integers(0, 5, 7).astype(float), rng.integers(0, 5, 7).astype(float)
        brute = (np.sign(b[:, None] - a[None, :])).mean()
        assert cliffs_delta(a, b) == pytest.approx(brute)
    assert cliffs_delta(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == 1.0
    assert cliffs_delta(np.array([2.0, 2.0]), np.array([2.0, 2.0])) == 0.0
    assert [delta_magnitude(x) for x in (0.1, -0.2, 0.4, -0.9)] == [
        "negligible",
        "small",
        "medium",
        "large",
    ]


def test_holm_adjusts_step_down_and_keeps_the_order() -> None:
    from desmrta.report.stats import holm

    # m = 4 tests: 4·0.01, 3·0.02, max(2·0.03, 0.06), max(0.04, 0.06); None is no test
    assert holm([0.03, None, 0.01, 0.04, 0.02]) == pytest.approx([0.06, None, 0.04, 0.06, 0.06])
    assert holm([0.5, 0.9]) == [1.0, 1.0]  # capped at 1
    assert holm([]) == []


def test_paired_comparisons_carry_effect_sizes_and_holm_p_values() -> None:
    from desmrta.report.stats import holm, p_method

    a = [10.0, 12.0, 11.0, 15.0, 9.0, 14.0, 13.0, 10.5]
    d = [1.5, -0.5, 2.0, 3.0, 0.75, 1.25, 2.5, -1.0]
    rows = [row("non-adaptive", "global", r, metrics(v, M3=v)) for r, v in enumerate(a)]
    rows += [row("arbr", "global", r, metrics(v + x, M3=v - 2 * x))
             for r, (v, x) in enumerate(zip(a, d, strict=True))]  # fmt: skip
    comps = paired(rows, seed=1)
    c = next(c for c in comps if c.metric == "M1")
    assert c.hl is not None and c.hl_low is not None and c.hl_high is not None
    assert c.hl_low <= c.hl <= c.hl_high and c.hl_confidence is not None
    assert c.cliffs_delta is not None and -1.0 <= c.cliffs_delta <= 1.0
    assert c.p_method == p_method(np.array(d)) == "exact"
    assert [x.p_holm for x in comps] == holm([x.p_value for x in comps])
    # M3's differences are −2 × M1's: the same ranks, the same p; two tests, so Holm
    # doubles both (M2, M4 and M5 are identical in every pair: no test)
    m3 = next(c for c in comps if c.metric == "M3")
    assert c.p_value is not None and m3.p_value == pytest.approx(c.p_value)
    assert c.p_holm == pytest.approx(2 * c.p_value) and m3.p_holm == pytest.approx(c.p_holm)
    assert sum(x.p_value is not None for x in comps) == 2
    assert p_method(np.array([1.0, 1.0, 2.0])) == "exact (all 2ⁿ sign patterns)"
    assert p_method(np.arange(1.0, 60.0)) == "normal approximation"


def test_a_metric_without_info_keeps_its_bare_name() -> None:
    from desmrta.interfaces import MetricInfo
    from desmrta.report.tables import labels, metric_info

    info = metric_info(["M1", "M4", "third_party_value"])
    assert info["M1"] == MetricInfo("total distance travelled", "m")
    assert info["third_party_value"] is None
    assert labels(info) == {
        "M1": "M1 total distance travelled [m]",
        "M4": "M4 max metric steps in a social area [steps]",
        "third_party_value": "third_party_value",
    }


def test_a_study_whose_scenario_files_are_gone_still_gets_its_maps(
    study: tuple[Path, Path], tmp_path: Path
) -> None:
    """The journal names the scenario file the world came from; moved to a machine without
    it, the report draws the paths on white and says why."""
    out, _ = study
    moved = tmp_path / "moved"
    shutil.copytree(out, moved, ignore=shutil.ignore_patterns("report"))
    journal = moved / "runs.jsonl"
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    for r in rows:
        r["scenario_file"] = str(tmp_path / "gone" / "r-i.toml")
    journal.write_text("".join(json.dumps(r) + "\n" for r in rows))
    result = invoke("report", moved)
    assert result.exit_code == 0, result.output
    page = (moved / "report" / "index.html").read_text()
    assert "R-I (world not drawn: the scenario file is gone)" in page
    assert (moved / "report" / "img" / "map-0.svg").is_file()


def test_figures_come_in_the_order_of_table_ii(tmp_path: Path) -> None:
    src = tmp_path / "study"
    src.mkdir()
    (src / "manifest.json").write_text(json.dumps({"study_name": "order", "root_seed": 1}))
    rows = [row("non-adaptive", "global", r, metrics(1.0 + r), scenario="Zeta") for r in range(2)]
    rows += [row("non-adaptive", "global", r, metrics(2.0), scenario="Alpha") for r in range(2)]
    for k, r in enumerate(rows):
        r["index"] = k  # the study ran Zeta first
    (src / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert invoke("report", src).exit_code == 0
    page = (src / "report" / "index.html").read_text()
    table = page[page.index("<h2>Table II") : page.index("<h2>Paired")]
    figs = page[page.index("<h2>Metrics per code") :]
    assert table.index(">Alpha<") < table.index(">Zeta<")
    assert figs.index("alt='Alpha'") < figs.index("alt='Zeta'")
