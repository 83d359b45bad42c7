"""`glider-adcp-nav`: the command-line entry point.

Each subcommand lives in its own module of this package, exposing ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their
subcommand runs, so `glider-adcp-nav simulate` does not load netCDF4 or rclpy.
The package's own errors print as one readable line and exit 2; anything else is a bug
and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import GliderAdcpNavError

#: subcommand -> module (relative to this package), in the order shown by --help.
SUBCOMMANDS = {
    "simulate": ".simulate",
    "process": ".process",
    "convert": ".convert",
    "navigate": ".navigate",
    "replay": ".replay",
    "demo": ".demo",
}


def _available():
    for name, module in SUBCOMMANDS.items():
        try:
            spec = importlib.util.find_spec(module, __name__)
        except ImportError:
            spec = None
        if spec is not None:
            yield name, module


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="glider-adcp-nav",
        description="Doppler-aided glider navigation and ocean current profiles.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module in _available():
        mod = importlib.import_module(module, __name__)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # the command line as given, for the products' history attribute
    args.command_line = " ".join(["glider-adcp-nav", *(sys.argv[1:] if argv is None
                                                        else map(str, argv))])
    try:
        return int(args._run(args) or 0)
    except GliderAdcpNavError as exc:
        print(f"glider-adcp-nav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
