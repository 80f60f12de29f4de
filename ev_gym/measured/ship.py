"""Build the shipped 1 Hz subset (ev_gym/data/trips) from the full TUM folder.

    python -m ev_gym.measured.ship ../shared/data/tum_bmw_i3 ev_gym/data/trips

`build_unrepaired` writes a trip at 1 Hz WITHOUT validation or repair (bins with a missing value stay
empty): the test input for the loader's repairs (tests/data/TripB28_unrepaired.csv.gz, SOC missing for
its last 12 %).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ev_gym.measured.load import TUM_CITATION, load_trip, tum_meta, write_trip
from ev_gym.measured.resample import resample_mean
from ev_gym.measured.schema import write_schema
from ev_gym.measured.tum import read_tum_raw

SUMMER_QUIET = ("TripA02", "TripA04", "TripA09", "TripA15", "TripA16", "TripA17", "TripA22", "TripA24",
                "TripA27", "TripA29", "TripA31")
WINTER = ("TripB02", "TripB16", "TripB17", "TripB18", "TripB21", "TripB22", "TripB23", "TripB24",
          "TripB25", "TripB26", "TripB30", "TripB31", "TripB35", "TripB38")
SHIPPED = SUMMER_QUIET + WINTER


def build(src_dir: Path, dst_dir: Path, names=SHIPPED) -> list[Path]:
    """Load each raw trip at 1 s (validated, repairs recorded) and write it in the generic schema."""
    return [write_trip(load_trip(src_dir / f"{n}.csv.gz", dt_s=1.0), dst_dir / f"{n}.csv.gz") for n in names]


def build_unrepaired(src: Path, dst: Path, dt_s: float = 1.0) -> Path:
    """A raw TUM trip averaged over `dt_s` bins (a bin with any NaN stays NaN), nothing validated or
    repaired, written in the generic schema with the overview metadata."""
    name = src.name.split(".")[0]
    frame, _ = resample_mean(read_tum_raw(src), dt_s)
    meta = {"name": name, "source": f"{src.name}, {dt_s:g} s means, not repaired ({TUM_CITATION})",
            "meta": tum_meta(src, name).to_dict(), "dt_s": dt_s}
    return write_schema(frame, dst, meta)


if __name__ == "__main__":
    for p in build(Path(sys.argv[1]), Path(sys.argv[2])):
        print(p, p.stat().st_size)
