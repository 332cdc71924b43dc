"""``desmrta validate``: check a scenario file (and its world) without running it."""

from __future__ import annotations

from pathlib import Path

import click

from desmrta.api import dumps_record, session_for
from desmrta.cli.plugin_warnings import loaded_registries


@click.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--strategy", help="as for run")
@click.option("--perception", help="as for run")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="as for run")
@click.option("--json", "as_json", is_flag=True, help="print exactly one JSON object on stdout")
def validate(
    file: Path,
    strategy: str | None,
    perception: str | None,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Check FILE: fields, world, spots, clearance and reachability of every task."""
    session = session_for(loaded_registries())
    scenario = session.load(file, strategy=strategy, perception=perception, overrides=overrides)
    # the run's context, as `desmrta run` builds it: random routes drawn for the seed
    ctx = session.context(scenario)
    s = scenario.spec
    if as_json:
        click.echo(
            dumps_record(
                {
                    "ok": True,
                    "file": str(file),
                    "scenario": s.name,
                    "world": scenario.world.name,
                    "world_source": str(scenario.world.source),
                    "strategy": s.strategy,
                    "perception": s.perception,
                    "social_cost": s.social_cost,
                    "seed": s.seed,
                    "robots": [r.id for r in s.robots],
                    "tasks": [t.id for t in s.tasks],
                    "humans": ctx.crowd.n,
                }
            )
        )
        return
    click.echo(
        f"ok: {file}: {len(s.robots)} robot(s), {len(s.tasks)} task(s), {ctx.crowd.n} "
        f"human(s) in world {scenario.world.name!r}; strategy {s.strategy}, perception "
        f"{s.perception}"
    )
