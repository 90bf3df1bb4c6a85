"""``demokit card PATH``: render a dataset's Hugging Face data card from its manifests."""

from __future__ import annotations

import click

from demokit.cli_util import force_option, out_file_option, summary


@click.command("card")
@click.argument("path", type=click.Path())
@out_file_option(help="Card to write (default: data_cards/<dataset>.md in a workspace, else PATH/README.md).")
@click.option("--license", "license_", default="apache-2.0", show_default=True, help="License in the card.")
@force_option
def command(path: str, out: str | None, license_: str, force: bool) -> None:
    """Write the data card of the dataset PATH (a folder with a demokit manifest.json)."""
    from demokit.cards import write_card
    from demokit.registry import check_dataset
    from demokit.resolve.audit import report_path

    check_dataset(path)  # a card of a dataset that does not pass validate would describe nothing usable
    written = write_card(path, out=out, force=force, audit_file=report_path(path), license=license_)
    summary(f"card: {written}")
