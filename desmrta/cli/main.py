"""``desmrta``: the command group, and the one place user errors become exit status 2."""

from __future__ import annotations

import sys
import traceback
from typing import Any

import click

from desmrta._version import __version__
from desmrta.errors import PluginError, UserError


class DesmrtaGroup(click.Group):
    """Turns :class:`UserError` into a one-line message and exit status 2, anywhere."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except UserError as exc:
            click.echo(f"error: {exc}", err=True)
            ctx.exit(2)
        except PluginError as exc:
            click.echo(f"error: plugin failure: {exc}", err=True)
            ctx.exit(1)
        except click.BadParameter as exc:
            # a bad option value is a mistake like any other: one line naming the option
            name = exc.param.opts[0] if exc.param is not None and exc.param.opts else None
            click.echo(f"error: {name}: {exc.message}" if name else f"error: {exc}", err=True)
            ctx.exit(2)
        except (click.exceptions.Exit, click.ClickException, click.Abort):
            raise
        except BrokenPipeError:
            # the reader went away (`desmrta run … | head`): not an error of ours
            import os

            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            ctx.exit(0)
        except Exception:  # an internal error keeps its traceback and says it is a bug
            traceback.print_exc()
            click.echo(
                "error: this is a bug in desmrta, not in your files; please report it "
                "with the traceback above",
                err=True,
            )
            ctx.exit(1)


@click.group(cls=DesmrtaGroup)
@click.version_option(__version__, prog_name="desmrta")
def cli() -> None:
    """Simulate teams of robots that share tasks among people."""


def _register() -> None:
    from desmrta.cli import plugins_cmd, run_cmd, study_cmd, tracking_cmd, validate_cmd, world_cmd
    from desmrta.cli.fuzz_cmd import fuzz
    from desmrta.cli.replay_cmd import replay

    cli.add_command(run_cmd.run)
    cli.add_command(plugins_cmd.plugins)
    cli.add_command(validate_cmd.validate)
    cli.add_command(world_cmd.world)
    cli.add_command(study_cmd.study)
    cli.add_command(study_cmd.report)
    cli.add_command(tracking_cmd.tracking)
    cli.add_command(replay)
    cli.add_command(fuzz)


_register()


def main() -> None:
    cli.main(prog_name="desmrta")
    sys.exit(0)
