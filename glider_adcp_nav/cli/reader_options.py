"""The reader options shared by `process`, `navigate` and `convert`.

``--adcp-orientation``, ``--heading-reference``, ``--magnetic-variation`` and
``--qc-config`` become one `glider_adcp_nav.io.load.ReaderOptions` (the choices are
explained in docs/seaglider.md). Bags carry their own choices and ignore them.
"""

from __future__ import annotations


def add_reader_arguments(parser) -> None:
    group = parser.add_argument_group("Seaglider reader options (p*.nc inputs)")
    group.add_argument("--adcp-orientation", choices=("auto", "up", "down"), default="auto",
                       help="ADCP looking up or down (default auto: the cells' own "
                            "consistency and the surface echo, then the mission's rule)")
    group.add_argument("--heading-reference", choices=("glider", "adcp", "file"),
                       default="glider", help="heading that orients the ADCP velocities "
                                              "(default glider)")
    group.add_argument("--magnetic-variation", default="auto", metavar="DEG|auto",
                       help="magnetic variation, degrees east (default: from the file)")
    group.add_argument("--qc-config", default=None, metavar="YAML",
                       help="ADCP QC settings (AdcpQcConfig keys, top level or section qc)")


def reader_options(args):
    """ReaderOptions from parsed arguments; ConfigError naming the flag at fault."""
    import math

    from ..errors import ConfigError
    from ..io.load import ReaderOptions
    from ..qc import AdcpQcConfig

    text = args.magnetic_variation
    if text == "auto":
        magvar = "auto"
    else:
        try:
            magvar = float(text)
        except ValueError as exc:
            raise ConfigError("--magnetic-variation",
                              f"{text!r} is neither 'auto' nor degrees") from exc
        if not (math.isfinite(magvar) and abs(magvar) <= 180.0):
            raise ConfigError("--magnetic-variation", f"{text!r} is not in [-180, 180] deg")
    qc = None
    if args.qc_config is not None:
        try:
            qc = AdcpQcConfig.from_yaml(args.qc_config, "qc", section_required=False)
        except ConfigError as exc:
            raise ConfigError(f"--qc-config {args.qc_config}", str(exc)) from exc
    return ReaderOptions(adcp_orientation=args.adcp_orientation,
                         heading_reference=args.heading_reference,
                         magnetic_variation_deg=magvar, qc=qc)


#: (flag, argparse attribute, default) of the reader options.
_FLAGS = (("--adcp-orientation", "adcp_orientation", "auto"),
          ("--heading-reference", "heading_reference", "glider"),
          ("--magnetic-variation", "magnetic_variation", "auto"),
          ("--qc-config", "qc_config", None))


def warn_if_ignored(args, inputs, command: str) -> None:
    """Warn when reader options were given and some inputs are bags (which ignore them)."""
    import sys
    from pathlib import Path

    given = [flag for flag, attr, default in _FLAGS if getattr(args, attr) != default]
    bags = [Path(p).name for p in inputs if not str(p).endswith(".nc")]
    if given and bags:
        shown = ", ".join(bags[:3]) + (f" and {len(bags) - 3} more" if len(bags) > 3 else "")
        verb = "applies" if len(given) == 1 else "apply"
        print(f"glider-adcp-nav {command}: warning: {', '.join(given)} {verb} to Seaglider "
              f"p*.nc files; ignored for the bag(s) {shown}", file=sys.stderr)
