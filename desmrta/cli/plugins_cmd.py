"""``desmrta plugins``: what is installed, who provides it, and what failed to load."""

from __future__ import annotations

import json
from typing import Any

import click

from desmrta.plugins import KINDS, default_registries
from desmrta.registry import Provider


@click.command()
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
def plugins(as_json: bool) -> None:
    """List every registered strategy, perception model, loader, … with its provider."""
    regs = default_registries()
    data = {
        kind: [
            {
                "name": e.name,
                "description": e.description,
                "distribution": e.provider.distribution,
                "version": e.provider.version,
                "plugin": e.provider.plugin,
            }
            for e in reg.entries()
        ]
        for kind, reg in regs.all().items()
    }
    failed = [
        {
            "plugin": f.plugin,
            "distribution": f.distribution,
            "version": f.version,
            "reason": f.reason,
        }
        for f in regs.failures
    ]
    clashes: list[dict[str, Any]] = [
        {"kind": kind, "name": name, "providers": [_provider(e.provider) for e in entries]}
        for kind, reg in regs.all().items()
        for name, entries in reg.clashes().items()
    ]
    overridden: list[dict[str, Any]] = [
        {
            "kind": kind,
            "name": lost.name,
            "fallback": _provider(lost.provider),
            "by": _provider(won.provider),
        }
        for kind, reg in regs.all().items()
        for lost, won in reg.overridden()
    ]
    if as_json:
        click.echo(
            json.dumps(
                {"plugins": data, "failed": failed, "clashes": clashes, "overridden": overridden}
            )
        )
        return
    for kind, entries in data.items():
        click.echo(f"{kind}:")
        for e in entries:
            click.echo(f"  {e['name']:<14} {_dist(e)} ({e['plugin']})  {e['description']}")
    for o in overridden:
        click.echo(
            f"overridden {KINDS[o['kind']]} {o['name']!r}: fallback {o['fallback']['plugin']} "
            f"({_dist(o['fallback'])}) by {o['by']['plugin']} ({_dist(o['by'])})"
        )
    for c in clashes:
        who = " and ".join(f"{p['plugin']} ({_dist(p)})" for p in c["providers"])
        click.echo(
            f"CLASH {KINDS[c['kind']]} {c['name']!r}: registered by {who}; asking for it fails"
        )
    for f in failed:
        click.echo(f"FAILED {f['plugin']} ({_dist(f)}): {f['reason']}")


def _provider(p: Provider) -> dict[str, str]:
    return {"plugin": p.plugin, "distribution": p.distribution, "version": p.version}


def _dist(item: dict[str, str]) -> str:
    """``desmrta 0.1.0``, or the distribution alone when it has no version."""
    return f"{item['distribution']} {item['version']}".strip()
