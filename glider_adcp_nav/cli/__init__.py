"""`glider-adcp-nav`: the command-line entry point.

Each subcommand lives in its own module of this package, exposing ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their
subcommand runs, so `glider-adcp-nav simulate` does not load netCDF4 or rclpy.
The package's own errors print as one readable line and exit 2; anything else is a bug
and keeps its traceback. BLAS runs with `--blas-threads` threads (default 1): the
estimators' matrices are small, and threaded BLAS on a busy machine mostly waits for
cores (bench/bench_estimators.py).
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
    parser.add_argument("--blas-threads", type=_positive_int, default=1, metavar="N",
                        help="threads of the linear algebra (BLAS) library (default 1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module in _available():
        mod = importlib.import_module(module, __name__)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def blas_threads(n: int):
    """Context in which every loaded BLAS library (numpy's, scipy's) uses n threads."""
    import numpy  # noqa: F401  (load the BLAS libraries first: only loaded ones are limited)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=n, user_api="blas")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # the command line as given, for the products' history attribute
    args.command_line = " ".join(["glider-adcp-nav", *(sys.argv[1:] if argv is None
                                                        else map(str, argv))])
    try:
        with blas_threads(args.blas_threads):
            return int(args._run(args) or 0)
    except GliderAdcpNavError as exc:
        print(f"glider-adcp-nav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
