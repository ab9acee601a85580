"""`imubench estimators`: list the registry with tags and parameters."""
from __future__ import annotations

import click
from rich.table import Table

from ..estimators.base import estimator_class, list_estimators
from .common import console, user_errors


@click.command("estimators")
@click.option("--verbose", "-v", is_flag=True, help="Show each parameter's meaning and unit.")
@user_errors
def estimators_cmd(verbose: bool) -> None:
    """List registered estimators: family, 6D/9D, causality, look-ahead, parameters."""
    table = Table(title="Registered estimators")
    for col in ("name", "family", "sensors", "heading", "causal", "look-ahead", "parameters (defaults)"):
        table.add_column(col)
    for name in list_estimators():
        try:
            cls = estimator_class(name)
        except Exception as exc:  # noqa: BLE001 - a broken plugin is shown, not fatal
            table.add_row(name, "[red]unavailable[/]", "", "", "", "", f"{type(exc).__name__}: {exc}")
            continue
        t = cls.tags
        defaults = cls.param_defaults()
        if verbose:
            params = "\n".join(f"{k}={v!r} ({cls.param_spec[k].describe() if k in cls.param_spec else 'undeclared'}): "
                               f"{cls.param_help.get(k, '')}" for k, v in defaults.items())
        else:
            params = ", ".join(f"{k}={v!r}" for k, v in defaults.items())
        table.add_row(name, t.family, "9D" if t.uses_mag else "6D", "yes" if t.estimates_heading else "no",
                      "yes" if t.causal else "no", str(t.lookahead_samples), params)
    console.print(table)


def register(main: click.Group) -> None:
    main.add_command(estimators_cmd)
