from __future__ import annotations

import click

from demokit.cli_util import force_option, json_option, out_dir_option, print_json, summary


@click.command("subsample")
@click.argument("path", type=click.Path(), required=False)
@click.option("--n", "n", type=int, help="Subset size (or use --sizes).")
@click.option("--seed", type=int, help="Split seed (or use --seeds).")
@click.option("--sizes", help="Several sizes: 25,50,100.")
@click.option("--seeds", help="Several split seeds: 0-4 or 0,1,2.")
@click.option("--val", help="Validation episodes carved from each seed's permutation: a count or a fraction.")
@click.option("--include-failed", is_flag=True, help="Also draw from unsuccessful episodes.")
@click.option("--keep-duplicate-seeds", is_flag=True, help="Keep later episodes that repeat a reset seed.")
@out_dir_option(help="Output root: one n<size>-seed<seed>/ folder per subset.")
@force_option
@json_option
def command(
    path: str | None,
    n: int | None,
    seed: int | None,
    sizes: str | None,
    seeds: str | None,
    val: str | None,
    include_failed: bool,
    keep_duplicate_seeds: bool,
    out: str | None,
    force: bool,
    as_json: bool,
) -> None:
    """Nested, seeded subsets of PATH: for one seed, n=25 is the first 25 of n=50, itself the first 50 of n=100.

    Eligible: successful episodes, first occurrence of each reset seed. Each subset is a ManiSkill .h5/.json
    (episode groups copied) with a split manifest. Inside a workspace, PATH defaults to every
    demos/<env>/<name> and --out to splits/<env>/<name>.
    """
    from demokit.splits.subsample import subsample_command

    results = subsample_command(
        path, out, n, seed, sizes, seeds, val, include_failed, keep_duplicate_seeds, force
    )
    if as_json:
        print_json([{**vars(r), "dir": str(r.dir), "source": str(r.source)} for r in results])
    train = [r for r in results if r.role == "train"]
    vals = [r for r in results if r.role == "validation"]
    roots = sorted({str(r.dir.parent) for r in results})
    extra = f" + {len(vals)} validation sets" if vals else ""
    summary(f"subsample: {len(train)} subsets{extra} -> {', '.join(roots)}")
