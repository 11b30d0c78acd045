"""The ``vbijax`` console script."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vbijax", description="Differentiable vehicle–bridge interaction simulator.")
    sub = p.add_subparsers(dest="command", required=True)
    ver = sub.add_parser("verify", help="rerun the seed's quarter-car and half-car verification cases",
                         description="Rerun the seed's two verification cases; write fig_8_4.png, fig_8_5.png "
                                     "and verification.md (frequencies in Hz, DFT peaks in Hz and m/s²).")
    ver.add_argument("--out", type=Path, default=Path("verify_out"), help="output directory (default: verify_out)")
    return p


class _UserError(Exception):
    pass


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    args = _parser().parse_args(argv)
    try:
        if args.command == "verify":
            from ._verify import run

            if args.out.exists() and not args.out.is_dir():
                raise _UserError(f"--out: {args.out} exists and is not a directory")
            text = run(args.out, progress=lambda m: print(m, file=sys.stderr))
            print(text)
            print(f"wrote {args.out / 'fig_8_4.png'}, {args.out / 'fig_8_5.png'}, {args.out / 'verification.md'}",
                  file=sys.stderr)
        return 0
    except (_UserError, ValueError, OSError) as exc:
        print(f"vbijax {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
