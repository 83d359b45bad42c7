"""`glider-adcp-nav replay BAG --rate R [--clock]`: replay_node as a command.

Publishes the bag's messages raw with their recorded timing scaled by R (0 = as fast as
the subscribers keep up), optionally with /clock, then exits. Extra ROS arguments (a
namespace, remaps) follow ``--ros-args``.
"""

from __future__ import annotations

HELP = "publish a bag's recorded messages into a running ROS graph"


def add_arguments(parser) -> None:
    parser.add_argument("bag", help="bag directory (rosbag2, MCAP or sqlite3) or a bare "
                                    ".mcap file")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="multiple of real time (default 1; 0 = as fast as possible)")
    parser.add_argument("--clock", action="store_true", help="also publish /clock")
    parser.add_argument("--topics", nargs="+", default=None,
                        help="replay only these topics (as recorded, relative, or under "
                             "--namespace; an unknown one is an error)")
    parser.add_argument("--wait-for-subscribers", type=float, default=10.0, metavar="S",
                        help="wait up to S seconds for a subscriber on every topic")
    parser.add_argument("--min-subscribers", type=int, default=1, metavar="N",
                        help="wait for N subscribers on every topic (the consuming nodes)")
    parser.add_argument("--namespace", default="", help="namespace to replay into (e.g. sg171)")


def ros_arguments(args) -> list[str]:
    """The node arguments equivalent to the command line."""
    from pathlib import Path

    from ..errors import DataFileError

    bag = Path(args.bag)
    if not (bag.is_dir() or (bag.is_file() and bag.suffix == ".mcap")):
        raise DataFileError(args.bag, "no such bag (a rosbag2 directory or an .mcap file)")
    ros = ["--ros-args", "-p", f"bag:={args.bag}", "-p", f"rate:={float(args.rate)}",
           "-p", f"clock:={'true' if args.clock else 'false'}",
           "-p", f"wait_for_subscribers_s:={float(args.wait_for_subscribers)}",
           "-p", f"min_subscribers:={int(args.min_subscribers)}"]
    if args.topics:
        ros += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in args.topics) + "]"]
    if args.namespace:
        ros += ["-r", f"__ns:=/{args.namespace.strip('/')}"]
    return ros


def run(args) -> int:
    from ..errors import ConfigError
    from ..nodes.replay_node import main

    if args.rate < 0:
        raise ConfigError("--rate", f"{args.rate!r} must be >= 0")
    return main(["glider-adcp-nav-replay"] + ros_arguments(args))
