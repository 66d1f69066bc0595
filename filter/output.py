"""Filter output files: ``t_s, inc_deg, azi_deg, tf_deg``, their sigmas, ``quality`` and the
filtered accelerometer ``fax_mps2, fay_mps2, faz_mps2`` (CSV or Parquet, by suffix)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from rssbench.errors import InputError
from rssbench.filter.base import AttitudeStream

COLUMNS = (
    "t_s",
    "inc_deg",
    "azi_deg",
    "tf_deg",
    "inc_sigma_deg",
    "azi_sigma_deg",
    "tf_sigma_deg",
    "quality",
    "fax_mps2",
    "fay_mps2",
    "faz_mps2",
)


def attitude_table(att: AttitudeStream) -> pa.Table:
    deg = np.rad2deg
    cols = [
        att.t_s,
        deg(att.inc_rad),
        deg(att.azi_rad),
        deg(att.tf_rad),
        deg(att.inc_sigma_rad),
        deg(att.azi_sigma_rad),
        deg(att.tf_sigma_rad),
        att.quality.astype(np.int64),
        *att.accel_filt_mps2.T,
    ]
    meta = {"filter": str(att.meta.get("filter", "")), "north": str(att.meta.get("north", ""))}
    return pa.table(dict(zip(COLUMNS, cols, strict=True))).replace_schema_metadata(meta)


def check_output_path(path: str | Path) -> Path:
    """Fail early (before any filtering) on an output path that cannot be written."""
    path = Path(path)
    if path.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise InputError(f"{path}: unknown output type {path.suffix.lower()!r}, expected .csv or .parquet")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected an output file name")
    if not path.parent.is_dir():
        raise InputError(f"{path}: folder {path.parent} does not exist")
    return path


def write_attitude(att: AttitudeStream, path: str | Path) -> Path:
    path = check_output_path(path)
    table = attitude_table(att)
    try:
        if path.suffix.lower() == ".csv":
            pacsv.write_csv(table, path)
        else:
            pq.write_table(table, path)
    except (pa.ArrowException, OSError) as exc:
        raise InputError(f"{path}: cannot write: {exc}") from None
    return path


class AttitudeWriter:
    """Append filter output chunk by chunk to one CSV or Parquet file (memory constant in the
    run length); the file is the one :func:`write_attitude` writes for the whole stream."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_output_path(path)
        self._writer: pq.ParquetWriter | pacsv.CSVWriter | None = None
        self.rows = 0

    def write(self, att: AttitudeStream) -> None:
        table = attitude_table(att)
        try:
            if self._writer is None:
                if self.path.suffix.lower() == ".csv":
                    self._writer = pacsv.CSVWriter(self.path, table.schema)
                else:
                    self._writer = pq.ParquetWriter(self.path, table.schema)
            self._writer.write_table(table)
        except (pa.ArrowException, OSError) as exc:
            raise InputError(f"{self.path}: cannot write: {exc}") from None
        self.rows += table.num_rows

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> AttitudeWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
