from __future__ import annotations

from typing import TYPE_CHECKING

import click

from demokit.cli_util import command_line, force_option, json_option, out_dir_option, print_json, summary

if TYPE_CHECKING:
    from demokit.splits.subsample import SplitGrid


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
    from demokit.resolve.splits import subsample_jobs
    from demokit.splits.subsample import subsample_many

    grid = _grid(
        n, seed, sizes, seeds, val, include_failed=include_failed, keep_duplicate_seeds=keep_duplicate_seeds
    )
    results = subsample_many(subsample_jobs(path, out), grid, force, command_line())
    if as_json:
        print_json([{**vars(r), "dir": str(r.dir), "source": str(r.source)} for r in results])
    train = [r for r in results if r.role == "train"]
    vals = [r for r in results if r.role == "validation"]
    roots = sorted({str(r.dir.parent) for r in results})
    extra = f" + {len(vals)} validation sets" if vals else ""
    summary(f"subsample: {len(train)} subsets{extra} -> {', '.join(roots)}")


def _grid(
    n: int | None, seed: int | None, sizes: str | None, seeds: str | None, val: str | None, **flags: bool
) -> SplitGrid:
    """The split grid from the command's options and the workspace's defaults.

    ``--n``/``--sizes`` and ``--seed``/``--seeds`` exclude each other. Without them, a workspace's
    ``defaults.sizes``/``defaults.split_seeds`` apply; outside one, a size is required and the seed is 0.
    """
    from demokit.errors import BadInput
    from demokit.splits.seed_plan import parse_int_list, parse_val
    from demokit.splits.subsample import SplitGrid
    from demokit.workspace import find_workspace

    if n is not None and sizes is not None:
        raise BadInput("demokit subsample: give --n or --sizes, not both")
    if seed is not None and seeds is not None:
        raise BadInput("demokit subsample: give --seed or --seeds, not both")
    ws = find_workspace()
    if n is not None:
        size_list = [n]
    elif sizes is not None:
        size_list = parse_int_list(sizes, "sizes")
    elif ws is not None:
        size_list = list(ws.defaults.sizes)
    else:
        raise BadInput("demokit subsample: give --n N or --sizes 25,50,100")
    if seed is not None:
        seed_list = [seed]
    elif seeds is not None:
        seed_list = parse_int_list(seeds, "seeds")
    else:
        seed_list = list(ws.defaults.split_seeds) if ws is not None else [0]
    return SplitGrid.of(size_list, seed_list, val=parse_val(val), **flags)
