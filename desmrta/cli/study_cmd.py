"""``desmrta study``: run a study grid; ``desmrta report``: turn its journal into a report."""

from __future__ import annotations

import sys
from pathlib import Path

import click

#: failed runs listed in the summary (the journal has them all)
MAX_FAILURES_SHOWN = 20


@click.group()
def study() -> None:
    """Run grids of seeded simulations."""


@study.command("run")
@click.argument("study_file", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True, help="output folder")
@click.option("--jobs", type=int, help="workers (default: the CPU count)")
@click.option("--executor", default="local", show_default=True, help="executor plugin")
@click.option("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786")
@click.option("--runs", type=int, help="runs per cell, replacing the study's (quick looks)")
@click.option("--force", is_flag=True, help="start over in --out if its study changed")
@click.option("--retry-failed", is_flag=True, help="run again the runs whose journal row failed")
@click.option(
    "--accept-changed-plugins",
    is_flag=True,
    help="resume although a plugin changed since the journal began (recorded)",
)
def run(
    study_file: Path,
    out: Path,
    jobs: int | None,
    executor: str,
    scheduler: str | None,
    runs: int | None,
    force: bool,
    retry_failed: bool,
    accept_changed_plugins: bool,
) -> None:
    """Run (or resume) STUDY_FILE into --out: runs.jsonl, manifest.json, runs.parquet."""
    from desmrta.cli.plugin_warnings import loaded_registries
    from desmrta.study.runner import run_study

    loaded_registries()
    result = run_study(
        study_file,
        out,
        jobs=jobs,
        executor=executor,
        scheduler=scheduler,
        runs=runs,
        force=force,
        retry_failed=retry_failed,
        accept_changed_plugins=accept_changed_plugins,
    )
    for change in result.plugin_changes:
        click.echo(f"warning: resumed although {change} (recorded in the manifest)", err=True)
    retried = f" ({result.retried} of them retried)" if result.retried else ""
    click.echo(
        f"{result.planned} runs planned: {result.ran} run now{retried}, {result.skipped} "
        f"already in the journal, {len(result.failed)} failed; results in {result.out}",
        err=True,
    )
    if result.failed:
        shown = MAX_FAILURES_SHOWN
        for row in result.failed[:shown]:
            last = (row.get("error") or "").strip().splitlines()[-1:] or [""]
            click.echo(f"  failed {row['run_id']} ({row.get('strategy')}): {last[0]}", err=True)
        if len(result.failed) > shown:
            click.echo(f"  … and {len(result.failed) - shown} more", err=True)
        click.echo(
            f"  tracebacks are in the rows' 'error' field of {result.out / 'runs.jsonl'}",
            err=True,
        )
        sys.exit(1)


@click.command()
@click.argument("study_dir", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), help="report folder (default DIR/report)")
@click.option("--json", "as_json", is_flag=True, help="print exactly one JSON object on stdout")
def report(study_dir: Path, out: Path | None, as_json: bool) -> None:
    """Write the report of the study in STUDY_DIR: tables, figures and index.html."""
    from desmrta.report.build import build_report

    summary = build_report(study_dir, out)
    if as_json:
        from desmrta.api import dumps_record

        click.echo(dumps_record(summary.to_dict()))
        return
    click.echo(f"report written to {summary.out / 'index.html'}", err=True)
