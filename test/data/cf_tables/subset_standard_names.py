"""Writes cf-standard-name-table-subset.xml: the entries of a full CF standard name
table (its path the first argument) that the products use (NAMES), verbatim, so the
cfchecker test runs offline. Rerun when a product gains a standard name."""

import re
import sys
from pathlib import Path

NAMES = ("depth", "time", "latitude", "longitude", "eastward_sea_water_velocity",
         "northward_sea_water_velocity")


def main(full_table: str) -> None:
    text = Path(full_table).read_text()
    head = text[: text.index("<entry ")]
    entries = [m.group(0) for m in re.finditer(r'<entry id="([^"]+)">.*?</entry>', text, re.S)
               if m.group(1) in NAMES]
    missing = set(NAMES) - {re.search(r'id="([^"]+)"', e).group(1) for e in entries}
    if missing:
        sys.exit(f"not in the table: {sorted(missing)}")
    out = Path(__file__).with_name("cf-standard-name-table-subset.xml")
    out.write_text(head + "\n   ".join(entries) + "\n</standard_name_table>\n")


if __name__ == "__main__":
    main(sys.argv[1])
