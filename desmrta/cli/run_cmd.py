"""``desmrta run``: one seeded simulation of a scenario file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from desmrta.api import dumps_record, record_sources, run_scenario, write_outputs
from desmrta.cli.plugin_warnings import loaded_registries
from desmrta.interfaces import MetricInfo
from desmrta.plugins import Registries
from desmrta.report.codes import metric_names, metric_order

#: metric values per line of the plain output
PER_LINE = 5


@click.command()
@click.argument("scenario", type=click.Path(path_type=Path))
@click.option("--strategy", help="replanning strategy (default: the scenario's)")
@click.option("--perception", help="perception model (default: the scenario's)")
@click.option("--seed", type=click.IntRange(min=0), help="seed (default: the scenario's)")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="override a scenario field, VALUE in TOML (repeatable), e.g. comms.loss_probability=0.2",
)
@click.option("--json", "as_json", is_flag=True, help="print exactly one JSON object on stdout")
@click.option("--out", type=click.Path(path_type=Path), help="write run.json and trace.jsonl here")
def run(
    scenario: Path,
    strategy: str | None,
    perception: str | None,
    seed: int | None,
    overrides: tuple[str, ...],
    as_json: bool,
    out: Path | None,
) -> None:
    """Run SCENARIO once and report its metrics (every metric plugin's)."""
    if out is not None and out.exists() and not out.is_dir():
        from desmrta.errors import UserError

        raise UserError("expected a folder for --out, found a file", file=out)
    regs = loaded_registries()
    outcome = run_scenario(
        scenario,
        strategy=strategy,
        perception=perception,
        seed=seed,
        overrides=overrides,
        registries=regs,
        tracks=out is not None,
    )
    # the record says where its files are, so `desmrta replay` can find the map
    sources = record_sources(scenario, overrides)
    if out is not None:
        write_outputs(outcome, out, extra=sources)
    rec = {**outcome.record, **sources}
    if as_json:
        click.echo(dumps_record(rec))
        return
    status = "finished" if rec["finished"] else "UNFINISHED (time limit)"
    click.echo(
        f"{rec['scenario']}  strategy={rec['strategy']}  perception={rec['perception']}  "
        f"seed={rec['seed']}  {status} at t={rec['sim_time_s']:.2f} s"
    )
    for line in metric_lines(rec["metrics"], regs):
        click.echo(f"  {line}")
    for t in rec["tasks"]:
        when = (
            "not done"
            if not t["done"]
            else f"done by {t['completed_by']} at {t['completed_at_s']:.2f} s"
        )
        click.echo(f"  {t['id']}: {when}")
    for r in rec["robots"]:
        click.echo(
            f"  {r['id']}: {r['distance_m']:.2f} m, waited {r['waiting_time_s']:.2f} s, "
            f"{r['stops']} stops, {r['rebids']} rebids, halted {r['halt_time_s']:.2f} s"
        )
    c = rec["counters"]
    click.echo(
        f"  active coordinations {c['active_coordinations']}, rebids {c['rebids']}, "
        f"messages {c['messages_sent']} sent / {c['messages_lost']} lost"
    )
    if out is not None:
        click.echo(f"  wrote {out / 'run.json'} and {out / 'trace.jsonl'}")


def metric_lines(metrics: dict[str, Any], regs: Registries) -> list[str]:
    """The run's metric values, ``M1 12.34 m``, in the metric plugins' order (the paper's
    M1–M5 first), :data:`PER_LINE` to a line; the unit is the plugin's ``MetricInfo``."""
    info: dict[str, MetricInfo] = {}
    for entry in regs.metrics.entries():
        for name, i in (getattr(entry.obj, "info", None) or {}).items():
            info.setdefault(str(name), i)
    row = {"status": "ok", "metrics": metrics}
    shown = []
    for name in metric_names([row], metric_order(regs)):
        value = metrics[name]
        unit = info[name].unit if name in info and value is not None else ""
        shown.append(f"{name} {_value(value)}" + (f" {unit}" if unit else ""))
    return ["   ".join(shown[k : k + PER_LINE]) for k in range(0, len(shown), PER_LINE)]


def _value(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, int):  # bool too
        return str(v)
    return f"{float(v):.2f}"
