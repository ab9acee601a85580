"""One option vocabulary: every option of every command has help text, and the shared options
have the same spelling and short flag everywhere."""
from __future__ import annotations

import click

from imubench.cli import main

SHARED = {"--estimators": "-e", "--datasets": "-d", "--trials": "-t", "--output": "-o", "--jobs": "-j",
          "--quiet": "-q"}


def commands():
    ctx = click.Context(main)

    def walk(cmd, path):
        if isinstance(cmd, click.Group):
            for n in cmd.list_commands(ctx):
                yield from walk(cmd.get_command(ctx, n), f"{path} {n}")
        yield path, cmd

    return list(walk(main, "imubench"))


def test_every_option_has_help():
    missing = [f"{path} {max(p.opts, key=len)}" for path, cmd in commands() for p in cmd.params
               if isinstance(p, click.Option) and not p.hidden and not (p.help or "").strip()]
    assert not missing, f"options without help: {missing}"


def test_shared_options_have_one_spelling():
    shorts: dict[str, set[str]] = {}
    for path, cmd in commands():
        for p in cmd.params:
            if not isinstance(p, click.Option):
                continue
            long = max(p.opts, key=len)
            for o in p.opts:
                if not o.startswith("--"):
                    shorts.setdefault(o, set()).add(long)
            if long in SHARED and not p.hidden:
                assert SHARED[long] in p.opts, f"{path} {long} lacks {SHARED[long]}"
    clash = {s: sorted(longs) for s, longs in shorts.items() if len(longs) > 1}
    assert not clash, f"one short flag, several options: {clash}"
    # the old spelling of tune's option still works, hidden
    tune = dict(commands())["imubench tune"]
    alias = next(p for p in tune.params if "--estimator" in p.opts)
    assert alias.hidden


def test_data_root_is_a_directory_everywhere():
    for path, cmd in commands():
        for p in cmd.params:
            if "--data-root" in getattr(p, "opts", []):
                assert isinstance(p.type, click.Path) and not p.type.file_okay, path
