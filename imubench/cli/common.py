"""Helpers shared by the CLI commands: error handling and exit codes (documented in the README).

Exit codes: 0 success; 1 a check failed (e.g. `datasets verify`, `check`); 2 bad usage
(unknown estimator/dataset/metric name, bad option or input; a damaged manifest, a run directory
another run holds, a results file that cannot be written); 3 the run finished but some jobs
failed; 4 the run stopped before the end (Dask scheduler lost, no worker within --timeout:
finished jobs kept, resumable; a signal gives 128 + its number, 130 for SIGINT, 143 for SIGTERM).
A usage error is one message line; any other exception is a bug and shows its
traceback; ``imubench --debug`` shows the traceback of usage errors too.
"""
from __future__ import annotations

import atexit
import functools
import json
import os
import sys
import threading

import click
from rich.console import Console
from rich.markup import escape

from ..core.errors import UsageError
from ..core.names import UnknownNameError
from ..core.trial import TrialValidationError
from ..datasets import DataNotFoundError, DatasetFormatError
from ..datasets.config import use_catalogs

EXIT_CHECK_FAILED = 1
EXIT_USAGE = 2
EXIT_JOBS_FAILED = 3
EXIT_INTERRUPTED = 4

#: what the user can fix: a one-line message and exit 2 (click's own usage errors exit 2 too)
USER_ERRORS = (UsageError, UnknownNameError, DataNotFoundError, DatasetFormatError, TrialValidationError,
               FileNotFoundError)

class CommandConsole:
    """The running command's rich :class:`~rich.console.Console` (stdout, or stderr), made when
    the command first prints, so its width is ``$COLUMNS`` (else the terminal's) as it is for this
    command; a process that runs several commands (a notebook, the tests) gets one per command.
    Outside a command, one console per process. Attribute access goes to that console."""

    def __init__(self, stderr: bool = False):
        self._stderr = stderr
        self._outside: Console | None = None

    def current(self) -> Console:
        ctx = click.get_current_context(silent=True)
        if ctx is None:
            if self._outside is None:
                self._outside = Console(stderr=self._stderr)
            return self._outside
        meta = ctx.find_root().meta
        key = f"imubench.console.{'stderr' if self._stderr else 'stdout'}"
        if key not in meta:
            meta[key] = Console(stderr=self._stderr)
        return meta[key]

    def __getattr__(self, name):
        return getattr(self.current(), name)

    def __enter__(self):
        return self.current().__enter__()

    def __exit__(self, *exc):
        return self.current().__exit__(*exc)


console = CommandConsole()
err_console = CommandConsole(stderr=True)


_DONE: list[bool] = []


def exit_without_teardown() -> None:
    """Say that the command has written and flushed everything it makes: the ``imubench``
    process then ends with ``os._exit`` after the atexit handlers, skipping the interpreter's
    teardown of every module (0.2-0.3 s after a warm ``imubench run``)."""
    _DONE.append(True)


def fast_exit(code: object) -> None:
    """End the process now if the command called :func:`exit_without_teardown` and no other
    thread runs: atexit handlers (logging, coverage, multiprocessing), stdout and stderr flushed,
    then ``os._exit(code)``. Returns without doing anything otherwise."""
    if not _DONE or threading.active_count() > 1:
        return
    if code is None:
        status = 0
    elif isinstance(code, int):
        status = code
    else:  # sys.exit("message") prints the message and exits 1
        print(code, file=sys.stderr)
        status = 1
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def debug_enabled() -> bool:
    """Whether ``imubench --debug`` was given (False outside a click command)."""
    ctx = click.get_current_context(silent=True)
    return bool(ctx and ctx.find_root().params.get("debug"))


def user_errors(fn):
    """Turn the errors of :data:`USER_ERRORS` into a one-line message and exit code 2; every other
    exception propagates with its traceback, and with ``--debug`` so do these."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except USER_ERRORS as exc:
            if debug_enabled():
                raise
            err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
            sys.exit(EXIT_USAGE)

    return wrapper


def _use_catalogs(ctx, param, value):
    """click callback of ``--catalog``: the files join the catalogues until the command ends."""
    if value:
        use_catalogs(value)
        ctx.call_on_close(lambda: use_catalogs(()))


#: ``--catalog FILE`` (repeatable) on every command that takes datasets
CATALOG = click.option("--catalog", "catalogs", multiple=True, expose_value=False, callback=_use_catalogs,
                       type=click.Path(exists=True, dir_okay=False), metavar="FILE",
                       help="Dataset catalogue (TOML, the schema of datasets.toml), read after the built-in one, "
                            "$IMUBENCH_CATALOG and ./imubench.toml; a later entry of a name wins. Repeatable.")


def _dataset_options(ctx, param, value):
    """click callback of ``--dataset-option``: ``("euroc.subtract_bias=true",)`` -> ``{"euroc": {...}}``."""
    from ..runner.plan import parse_dataset_options
    try:
        return parse_dataset_options(value or ())
    except UsageError as exc:
        raise click.BadParameter(str(exc)) from exc


#: ``--dataset-option NAME.KEY=VALUE`` (repeatable) on the commands that load trials
DATASET_OPTION = click.option(
    "--dataset-option", "dataset_options", multiple=True, callback=_dataset_options, metavar="DATASET.KEY=VALUE",
    help="Change an adapter option of a dataset for this command, repeatable (e.g. euroc.subtract_bias=true, "
         "sassari.segments=true; `imubench datasets info NAME` lists them). Recorded in the manifest; part of the "
         "cache key.")


def csv_list(ctx, param, value):
    """click callback: ``"a,b"`` -> ``["a", "b"]``."""
    if value is None:
        return None
    return [v.strip() for v in value.split(",") if v.strip()]


def command_line(ctx: click.Context) -> list[str]:
    """The command as a user could type it again: ``imubench <cmd>`` plus every non-default option."""
    parts = ctx.command_path.split()
    parts[0] = "imubench"
    for param in ctx.command.params:
        if not isinstance(param, click.Option):
            value = ctx.params.get(param.name)
            if value is not None:
                parts.append(str(value))
            continue
        value = ctx.params.get(param.name)
        if value is None or value == param.default or value is False or value == () or value == {}:
            continue
        if isinstance(value, dict):   # --dataset-option, parsed by its callback: back to NAME.KEY=VALUE
            value = [f"{name}.{k}={v if isinstance(v, str) else json.dumps(v)}"
                     for name, opts in value.items() for k, v in opts.items()]
        flag = max(param.opts, key=len)
        if param.is_flag:
            parts.append(flag)
        elif param.multiple:
            for v in value:
                parts += [flag, str(v)]
        else:
            parts += [flag, ",".join(value) if isinstance(value, list) else str(value)]
    return parts


PLUGIN_HELP = ("Python file (FILE.py) or module (package.module) that registers estimators or datasets; "
               "repeatable. $IMUBENCH_PLUGINS adds more (os.pathsep-separated).")


def plugin_option(fn):
    """Add ``--plugin FILE.py|MODULE`` (repeatable) to a command: the plugins (and
    ``$IMUBENCH_PLUGINS``) are imported before the command runs, and the command receives the
    resolved list as ``plugins`` (what a manifest records). An import failure exits 2."""

    @functools.wraps(fn)
    def wrapper(*args, plugins=(), **kwargs):
        from ..core.plugins import load_plugins, plugin_specs
        loaded = user_errors(lambda: load_plugins(plugin_specs(plugins)))()
        return fn(*args, plugins=loaded, **kwargs)

    return click.option("--plugin", "plugins", multiple=True, metavar="FILE.py|MODULE", help=PLUGIN_HELP)(wrapper)


def run_params(params_file: str | None, set_options: tuple[str, ...], labels: list[str] | None) -> dict:
    """Parameters by label from ``--params FILE`` and ``--set`` (``--set`` wins; a note on
    stderr for each value both give). File entries for labels not in ``labels`` are left out
    (a parameter file may hold many estimators); ``--set`` for one is an error (by the planner)."""
    from ..runner.api import load_params_file
    from ..runner.plan import canonical_label, merge_params, parse_set_options

    file_params = load_params_file(params_file) if params_file else {}
    if labels is not None:
        wanted = {canonical_label(x) for x in labels}
        file_params = {k: v for k, v in file_params.items() if k in wanted}
    return merge_params(file_params, parse_set_options(set_options),
                        note=lambda text: err_console.print(f"note: {text}", highlight=False, soft_wrap=True))


def job_progress(label: str, quiet: bool):
    """A rich progress bar of finished jobs on stderr (``imubench run``, ``imubench sweep``) and the
    ``progress(done, total, failed)`` callback that drives it; ``quiet``: no bar."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(TextColumn(f"[bold]{label}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(), TextColumn("ETA"),
                   TimeRemainingColumn(), console=err_console.current(), disable=quiet, transient=False)
    task = bar.add_task("jobs", total=None, failed=0)

    def on_progress(done: int, total: int, failed: int) -> None:
        if not bar.live.is_started:
            bar.start()
        bar.update(task, completed=done, total=total, failed=failed)

    return bar, on_progress


def preloading(on_progress, target):
    """``on_progress`` that also runs ``target`` (imports of what the command needs once the jobs
    are done: pandas, plotting, statistics) in a background thread the first time the run
    reports a job left to compute: the imports then overlap the workers' start-up and the jobs
    instead of preceding or following them, and a run served from the cache never starts it.
    The command may import the same modules meanwhile (Python's import locks make it wait for
    the thread's import, not import twice). Returns the callback and the list that receives the
    thread, for the command to join before it exits."""
    started: list = []

    def wrapped(done: int, total: int, failed: int) -> None:
        if not started and done < total:
            thread = threading.Thread(target=target, name="imubench-preload", daemon=True)
            thread.start()
            started.append(thread)
        if on_progress:
            on_progress(done, total, failed)
    return wrapped, started


def exit_interrupted(exc, resume_command: str | None = None) -> None:
    """Say what an interrupted run kept and how to finish it, then exit 128 + signal (or 4)."""
    err_console.print(f"[bold yellow]interrupted:[/] {exc.reason}: {exc.done} of {exc.total} jobs finished "
                      f"and kept in {exc.run_dir}", highlight=False, soft_wrap=True)
    err_console.print(f"resume with: {resume_command or exc.resume_command}", highlight=False, soft_wrap=True)
    sys.exit(128 + exc.signum if exc.signum else EXIT_INTERRUPTED)
