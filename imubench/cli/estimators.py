"""`imubench estimators`: list the registry with tags and parameters; `--check NAME` runs the
conformance checks on one estimator."""
from __future__ import annotations

import sys

import click
from rich.table import Table

from ..core.registry import RegistryConflict
from ..estimators.base import REGISTRY, estimator_class, get_estimator, list_estimators
from ..report.terminal import print_table
from .common import EXIT_CHECK_FAILED, console, err_console, plugin_option, user_errors

CHECK_STYLE = {"passed": "green", "failed": "bold red", "xfailed": "yellow", "xpassed": "yellow", "skipped": "dim"}
CHECK_WORDS = {"passed": "pass", "failed": "FAIL", "xfailed": "known failure", "xpassed": "pass (declared failing)",
               "skipped": "n/a"}


def _check(name: str) -> None:
    """The conformance table of one estimator; exit 1 when a check fails."""
    from ..estimators.checks import CHECKS, run_check

    cls = estimator_class(name)
    table = Table(title=f"conformance checks of '{name}' ({cls.__module__}.{cls.__qualname__})", title_justify="left")
    for col in ("check", "result", "what it checks", "reason"):
        table.add_column(col, overflow="fold")
    results = []
    with console.status(f"checking {name}", spinner="dots") as status:
        for c in CHECKS:
            status.update(f"checking {name}: {c.name}")
            res = run_check(name, c.name)
            results.append(res)
            table.add_row(c.name, f"[{CHECK_STYLE[res.status]}]{CHECK_WORDS[res.status]}[/]", c.doc, res.message)
    print_table(console, table)
    failed = [r.check for r in results if r.status == "failed"]
    counts = {s: sum(r.status == s for r in results) for s in CHECK_WORDS}
    console.print(f"{name}: {counts['passed'] + counts['xpassed']} passed, {counts['failed']} failed, "
                  f"{counts['xfailed']} known failures, {counts['skipped']} not applicable", highlight=False)
    if failed:
        err_console.print(f"[bold red]{name} fails:[/] {', '.join(failed)}", highlight=False)
        sys.exit(EXIT_CHECK_FAILED)


@click.command("estimators")
@click.option("--verbose", "-v", is_flag=True, help="Show each parameter's meaning and unit, and where each estimator "
                                                      "comes from.")
@click.option("--check", "check_name", default=None, metavar="NAME",
              help="Run the conformance checks on estimator NAME and print a pass/fail table with reasons "
                   "(exit 1 when a check fails).")
@plugin_option
@user_errors
def estimators_cmd(verbose: bool, check_name: str | None, plugins) -> None:
    """List registered estimators: family, 6D/9D, causality, look-ahead, parameters.

    A name that two different classes claim (two plugins, or a plugin and imubench) is shown as
    a conflict with both sources; using it is an error until one is renamed or removed.
    """
    if check_name:
        _check(check_name)
        return
    table = Table(title="Registered estimators")
    cols = ["name", "family", "sensors", "heading", "causal", "look-ahead", "parameters (defaults)"]
    for col in cols + (["source"] if verbose else []):
        table.add_column(col)
    for name in list_estimators():
        source = [REGISTRY.sources.get(name, "")] if verbose else []
        try:
            cls = estimator_class(name)
        except RegistryConflict as exc:
            table.add_row(name, "[bold red]conflict[/]", "", "", "", "", str(exc), *source)
            continue
        except Exception as exc:  # noqa: BLE001 - a broken plugin is shown, not fatal
            table.add_row(name, "[red]unavailable[/]", "", "", "", "", f"{type(exc).__name__}: {exc}", *source)
            continue
        defaults = cls.param_defaults()
        try:  # the default instance's tags: a learned model's shipped checkpoint sets its look-ahead
            t = get_estimator(name).tags
        except Exception as exc:  # noqa: BLE001 - e.g. shipped weights missing: shown, not fatal
            table.add_row(name, "[red]unavailable[/]", "", "", "", "", f"{type(exc).__name__}: {exc}")
            continue
        if verbose:
            params = "\n".join(f"{k}={v!r} ({cls.param_spec[k].describe() if k in cls.param_spec else 'undeclared'}): "
                               f"{cls.param_help.get(k, '')}" for k, v in defaults.items())
        else:
            params = ", ".join(f"{k}={v!r}" for k, v in defaults.items())
        table.add_row(name, t.family, "9D" if t.uses_mag else "6D", "yes" if t.estimates_heading else "no",
                      "yes" if t.causal else "no",
                      f"{t.lookahead_seconds:.3g} s" if t.lookahead_seconds else str(t.lookahead_samples), params,
                      *source)
    print_table(console, table)


def register(main: click.Group) -> None:
    main.add_command(estimators_cmd)
