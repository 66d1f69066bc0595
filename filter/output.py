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


def write_attitude(att: AttitudeStream, path: str | Path) -> Path:
    path = Path(path)
    table = attitude_table(att)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        pacsv.write_csv(table, path)
    elif suffix in (".parquet", ".pq"):
        pq.write_table(table, path)
    else:
        raise InputError(f"{path}: unknown output type {suffix!r}, expected .csv or .parquet")
    return path
