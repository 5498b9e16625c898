"""``sanet merge OUT SHARD...``: generation shards written to separate folders, as one data set."""

from __future__ import annotations

import argparse

from sanet.cli.common import out_dir


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("out", type=out_dir, help="the merged data set (new, or one to complete)")
    p.add_argument("shards", nargs="+", help="data set folders of `sanet generate --shard i/n`")


def run(a: argparse.Namespace) -> int:
    from sanet.data.merge import merge_shards

    s = merge_shards(a.out, a.shards)
    print(f"{a.out}: {s['copied']} episodes copied, {s['already_there']} already there")
    return 0
