"""``odolib data``: list the named sequences, or generate one.

    odolib data list                          names, descriptions, and whether cached
    odolib data make NAME [--out DIR] [--frames N] [--seed S]
                                              generate into DIR, or into the cache (print path)
    odolib data path NAME [--frames N]        the cached folder (generated if needed)
"""

from __future__ import annotations

import argparse
import time

from .sequences import data_root, describe_sequences, make_sequence, sequence_path

__all__ = ["add_data_command"]


def _list(args: argparse.Namespace) -> int:
    root = data_root()
    print(f"cache: {root}  (set ODOLIB_DATA to move it)")
    for name, desc in describe_sequences().items():
        cached = "cached" if (root / name / ".odolib-sequence.json").is_file() else "      "
        print(f"  {name:<18} {cached}  {desc}")
    return 0


def _make(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    if args.out:
        path = make_sequence(args.name, args.out, frames=args.frames, seed=args.seed)
    else:
        path = sequence_path(args.name, frames=args.frames, seed=args.seed)
    print(f"{args.name}: {path}  ({time.perf_counter() - start:.1f} s)")
    return 0


def _path(args: argparse.Namespace) -> int:
    print(sequence_path(args.name, frames=args.frames, seed=args.seed))
    return 0


def _frames(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--frames: expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"--frames: expected a positive number, got {n}")
    return n


def add_data_command(subparsers) -> argparse.ArgumentParser:
    """Register ``odolib data {list,make,path}`` on an argparse subparsers object."""
    p = subparsers.add_parser("data", help="the simulator's named sequences (list, make)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="data_command", required=True)
    lp = sub.add_parser("list", help="list the named sequences")
    lp.set_defaults(func=_list)
    for cmd, fn, helptext in (("make", _make, "generate a sequence (into the cache or --out DIR)"),
                              ("path", _path, "print the cached folder of a sequence")):
        mp = sub.add_parser(cmd, help=helptext)
        mp.add_argument("name", help="sequence name (see 'odolib data list')")
        mp.add_argument("--frames", type=_frames, default=None, help="only the first N frames")
        mp.add_argument("--seed", type=int, default=0, help="seed of world and noise (default 0)")
        if cmd == "make":
            mp.add_argument("--out", default=None, help="output folder (default: the cache)")
        mp.set_defaults(func=fn)
    return p
