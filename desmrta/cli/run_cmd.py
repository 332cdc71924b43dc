"""``desmrta run``: one seeded simulation of a scenario file."""

from __future__ import annotations

from pathlib import Path

import click

from desmrta.api import dumps_record, record_sources, run_scenario, write_outputs
from desmrta.cli.plugin_warnings import loaded_registries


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
    """Run SCENARIO once and report the paper's metrics."""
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
    m = rec["metrics"]
    status = "finished" if rec["finished"] else "UNFINISHED (time limit)"
    click.echo(
        f"{rec['scenario']}  strategy={rec['strategy']}  perception={rec['perception']}  "
        f"seed={rec['seed']}  {status} at t={rec['sim_time_s']:.2f} s"
    )
    m5 = "n/a" if m.get("M5") is None else f"{m['M5']:.2f} m"
    click.echo(
        f"  M1 {m['M1']:.2f} m   M2 {m['M2']:.2f} s   M3 {m['M3']:.1f}   M4 {m['M4']}   M5 {m5}"
    )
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
