"""The ``imubench`` command line: a thin click layer over the Python API (no logic of its own).

Commands live in the modules of ``COMMAND_MODULES``; each exposes ``register(group)``. They are
imported lazily: ``imubench run`` imports only ``cli/run.py`` (not scipy.stats, torch, …), so a
cached re-run starts fast. ``imubench --help`` imports them all.
"""
from __future__ import annotations

import importlib

import click

from .. import __version__

COMMAND_MODULES = ("run", "report", "estimators", "datasets", "tune", "train", "sweep", "check")


class LazyGroup(click.Group):
    """A click group that imports a command's module on first use (module name = command name,
    else every module is searched — e.g. ``plot`` lives in ``report``)."""

    _loaded: set[str] = set()

    def _load(self, module: str) -> None:
        if module in self._loaded:
            return
        self._loaded.add(module)
        try:
            mod = importlib.import_module(f"{__name__}.{module}")
        except ModuleNotFoundError as exc:  # a command module not written yet
            if exc.name != f"{__name__}.{module}":
                raise
            return
        mod.register(self)

    def get_command(self, ctx, cmd_name):
        if cmd_name in COMMAND_MODULES:
            self._load(cmd_name)
        if cmd_name not in self.commands:
            for module in COMMAND_MODULES:
                self._load(module)
        return super().get_command(ctx, cmd_name)

    def list_commands(self, ctx):
        for module in COMMAND_MODULES:
            self._load(module)
        return super().list_commands(ctx)

    def main(self, args=None, *rest, standalone_mode: bool = True, **extra):
        """click's ``main``; from the command line (``args`` None: not a test's ``CliRunner``), a
        command that finished cleanly ends the process without the interpreter's teardown
        (:func:`~imubench.cli.common.fast_exit`)."""
        try:
            return super().main(args, *rest, standalone_mode=standalone_mode, **extra)
        except SystemExit as exc:
            if args is None and standalone_mode:
                from .common import fast_exit
                fast_exit(exc.code)
            raise


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="imubench")
@click.option("--debug", is_flag=True, help="Show the traceback of every error, usage errors included.")
def main(debug: bool) -> None:
    """imubench: compare IMU attitude estimators (learned and classical) on real datasets."""
