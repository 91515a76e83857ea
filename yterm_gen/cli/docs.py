"""``ytgen docs``: the documentation that ships with the package, readable without the repository."""

from __future__ import annotations

import click

from yterm_gen.cli.base import main


@main.command("docs")
@click.argument("topic", required=False)
def docs_cmd(topic: str | None) -> None:
    """Print the documentation page TOPIC (Markdown, as in the repository's documentation folder);
    without TOPIC, list the pages. The pages ship in the installed package, so that every 'ytgen docs X'
    a help text names can be read wherever ytgen is installed."""
    from yterm_gen.errors import InputError
    from yterm_gen.resources import resource_dir

    folder = resource_dir("docs")
    pages = sorted(p.stem for p in folder.glob("*.md"))
    if topic is None:
        for name in pages:
            first = (folder / f"{name}.md").read_text(encoding="utf-8").lstrip("# ").splitlines()[0]
            click.echo(f"{name:<14} {first}")
        return
    name = topic.removesuffix(".md").removeprefix("docs/")
    if name not in pages:
        raise InputError(f"no documentation page '{topic}'; the pages are: {', '.join(pages)}")
    click.echo((folder / f"{name}.md").read_text(encoding="utf-8"), nl=False)
