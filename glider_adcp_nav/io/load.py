"""`load_dives`: read dive records from bags and Seaglider files, by what the path is.

- a rosbag2 directory (holding ``metadata.yaml``, e.g. ``*.mcap-bag`` from ``simulate``,
  or only one ``.mcap`` file: a recording cut short) or a single ``.mcap`` file ->
  `glider_adcp_nav.io.bag.read_dive_bag` (a truncated bag: its complete messages, with a
  `TruncatedBagWarning`);
- a Seaglider basestation file ``p*.nc`` -> `glider_adcp_nav.io.seaglider.read_seaglider_dive`;
- a directory of ``p*.nc`` files -> each of them, in name order.
"""

from __future__ import annotations

from pathlib import Path

from ..dive import DiveRecord
from ..errors import DataFileError


def is_bag_dir(path) -> bool:
    """A rosbag2 directory: metadata.yaml, or (a recorder killed before writing it) one
    .mcap file, which `io.bag` recovers."""
    path = Path(path)
    return path.is_dir() and ((path / "metadata.yaml").is_file()
                              or len(list(path.glob("*.mcap"))) == 1)


def dive_kind(path) -> str:
    """"bag" or "seaglider" for a path, or DataFileError saying what it is not."""
    path = Path(path)
    if not path.exists():
        raise DataFileError(path, "no such file or directory")
    if is_bag_dir(path):  # metadata.yaml, or one .mcap (a recording cut short)
        return "bag"
    if path.is_file() and path.suffix == ".mcap":
        return "bag"
    if path.is_file() and path.suffix == ".nc" and path.name.startswith("p"):
        return "seaglider"
    if path.is_file() and path.suffix == ".nc":
        raise DataFileError(path, "a netCDF file that is not a Seaglider dive file "
                                  "(p<glider><dive>.nc); truth files go to --truth")
    raise DataFileError(path, "not a dive input: expected a rosbag2 directory, an .mcap "
                              "file or a Seaglider p*.nc file")


def _expand(path: Path) -> list[Path]:
    if path.is_dir() and not is_bag_dir(path):
        files = sorted(path.glob("p*.nc"))
        if not files:
            raise DataFileError(path, "directory holds neither a rosbag2 bag nor p*.nc files")
        return files
    return [path]


def load_dives(paths) -> list[DiveRecord]:
    """Dive records from the given path(s) (module docstring), in order."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    records = []
    for given in paths:
        for path in _expand(Path(given)):
            kind = dive_kind(path)
            if kind == "bag":
                from .bag import read_dive_bag

                record, _rejected = read_dive_bag(path)
            else:
                from .seaglider import read_seaglider_dive

                record = read_seaglider_dive(path).record
            records.append(record)
    return records
