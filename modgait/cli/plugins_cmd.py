"""`modgait plugins`: the optimisers, controllers, objectives and recipes installed here."""

from __future__ import annotations

import json

import click


@click.command("plugins")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def plugins(as_json: bool) -> None:
    """List the installed plugins (entry-point groups modgait.optimisers, modgait.controllers,
    modgait.objectives, and the named recipes of modgait.recipes) with the package and
    version that provide each and a one-line description.

    A lab's package that declares entry points in these groups is picked up with no change
    to modgait: install it next to modgait on the server, the task manager's host and the
    workers (see docs/plugins.md and examples/modgait-example-plugins).
    """
    from modgait.recipes import recipes
    from modgait.sim.plugins import REGISTRIES, PluginError

    rows = []
    for kind, registry in {**REGISTRIES, recipes.kind: recipes}.items():
        for name in registry.names():
            info = registry.info(name)
            try:
                summary = registry.summary(name)
            except PluginError as exc:  # listed, but broken: say why
                summary = f"(fails to load: {exc})"
            rows.append({"kind": kind, "name": name, "package": info.package, "version": info.version, "summary": summary})
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    width = max(len(r["name"]) for r in rows) if rows else 4
    for r in rows:
        source = f"{r['package']} {r['version']}" if r["package"] else "?"
        click.echo(f"{r['kind']:<10} {r['name']:<{width}}  {source:<28} {r['summary']}")
