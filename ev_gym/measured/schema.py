"""Generic measured-trip schema: CSV (optionally .gz) or Parquet, units in the column names.

Required: time_s, speed_mps (or speed_kmh), battery_current_a (+ discharge), battery_voltage_v,
soc (0..1, or soc_pct), ambient_temp_c. Optional: elevation_m, battery_temp_c, heater_power_w (or
_kw), aircon_power_w (or _kw). Metadata: CSV header lines `# ev_gym-trip: {json}`, Parquet key
`ev_gym_trip`; JSON keys `name`, `source`, `meta` (TripMeta fields), `current_positive`
('discharge', default, or 'charge'). Full description: docs/measured_data.md.
"""

from __future__ import annotations

import gzip
import io
import json
import zlib
from pathlib import Path

import pandas as pd

from ev_gym.errors import DataError
from ev_gym.measured.columns import to_canonical

META_KEY = "ev_gym-trip"
PARQUET_META_KEY = b"ev_gym_trip"


def _open_text(path: Path):
    return gzip.open(path, "rt", encoding="utf-8") if path.suffix == ".gz" else open(path, encoding="utf-8")


def read_schema(path: str | Path) -> tuple[pd.DataFrame, dict]:
    """Generic-schema file -> (canonical SI frame at the file's rate, metadata dict)."""
    path = Path(path)
    meta: dict = {}
    try:
        if path.suffix == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            raw_meta = (table.schema.metadata or {}).get(PARQUET_META_KEY)
            meta = json.loads(raw_meta) if raw_meta else {}
            raw = table.to_pandas()
        else:
            with _open_text(path) as fh:
                text = fh.read()
            body = []
            for line in text.splitlines(keepends=True):
                if line.startswith("#"):
                    key, _, value = line[1:].partition(":")
                    if key.strip() == META_KEY:
                        meta = json.loads(value)
                else:
                    body.append(line)
            raw = pd.read_csv(io.StringIO("".join(body)))
    except (OSError, EOFError, zlib.error, ValueError, pd.errors.ParserError) as exc:
        raise DataError(f"cannot read trip file: {exc}", file=str(path)) from None
    if not isinstance(meta, dict):
        raise DataError(f"metadata line {META_KEY!r} must hold a JSON object", file=str(path), column=META_KEY)
    sign = {"discharge": 1.0, "charge": -1.0}.get(meta.get("current_positive", "discharge"))
    if sign is None:
        raise DataError("current_positive must be 'discharge' or 'charge'", file=str(path),
                        column="current_positive", value=meta.get("current_positive"))
    return to_canonical(raw, file=str(path), current_sign=sign), meta


def write_schema(frame: pd.DataFrame, path: str | Path, meta: dict, *, float_format: str = "%.6g") -> Path:
    """Write a canonical frame + metadata in the generic schema (.csv, .csv.gz or .parquet)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {**meta, "current_positive": "discharge"}
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(frame, preserve_index=False)
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               PARQUET_META_KEY: json.dumps(meta).encode()})
        pq.write_table(table, path)
        return path
    text = f"# {META_KEY}: {json.dumps(meta)}\n" + frame.to_csv(index=False, float_format=float_format)
    if path.suffix == ".gz":
        with gzip.GzipFile(path, "wb", mtime=0) as fh:
            fh.write(text.encode("utf-8"))
    else:
        path.write_text(text, encoding="utf-8")
    return path
