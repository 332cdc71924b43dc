"""The warnings every command that runs plugins prints first: failed plugins, name clashes."""

from __future__ import annotations

import click

from desmrta import plugins
from desmrta.plugins import Registries


def loaded_registries() -> Registries:
    """The installed plugins, after one stderr line per failed plugin and per name clash:
    a broken plugin is otherwise invisible until a name it provides is asked for."""
    regs = plugins.default_registries()
    for line in regs.problems():
        click.echo(f"warning: {line} (see `desmrta plugins`)", err=True)
    return regs
