"""``desmrta fuzz``: run randomised fault schedules and print a reproducer for each failure."""

from __future__ import annotations

from pathlib import Path

import click


@click.command()
@click.argument("scenario", type=click.Path(path_type=Path))
@click.option(
    "--strategy",
    "strategies",
    multiple=True,
    metavar="NAME",
    help="strategy to run every schedule under (repeatable; default: every installed one)",
)
@click.option(
    "--examples",
    type=click.IntRange(min=1),
    default=20,
    show_default=True,
    help="schedules to draw",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="seed of the schedules' numpy Generator",
)
@click.option(
    "--max-latency",
    "max_latency_s",
    type=click.FloatRange(min=0),
    default=1.0,
    show_default=True,
    help="largest message latency drawn [s]",
)
def fuzz(
    scenario: Path,
    strategies: tuple[str, ...],
    examples: int,
    seed: int,
    max_latency_s: float,
) -> None:
    """Draw fault schedules for SCENARIO (loss, latency, failures, slow-downs, partitions,
    people crossing the robots' paths), run each under every strategy and check the
    invariants. Prints one line per failing run, with the `desmrta run` command that
    replays it; exits 1 if any failed."""
    from desmrta.cli.plugin_warnings import loaded_registries
    from desmrta.study import fuzz as fz

    regs = loaded_registries()
    for name in strategies:
        regs.strategies.get(name, field="--strategy")
    names = list(strategies) or regs.strategies.names()
    runs = failed = 0
    for tgt, result in fz.fuzz(
        scenario, names, examples=examples, seed=seed, max_latency_s=max_latency_s
    ):
        runs += 1
        if result.violations:
            failed += 1
            click.echo(f"FAIL {', '.join(result.violations)}: {result.schedule.command(tgt)}")
    click.echo(
        f"fuzz: {examples} schedule(s) × {len(names)} strateg{'y' if len(names) == 1 else 'ies'}"
        f" = {runs} runs, {failed} failed (seed {seed})",
        err=True,
    )
    if failed:
        raise SystemExit(1)
