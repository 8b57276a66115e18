#!/usr/bin/env python3
"""Makes tests/data/parquet_types.parquet (run from the repository root; needs pyarrow):
a 20-row time series (t at 1 kHz, u_fl, u_fr as float64, `count` as int32) with extra columns
of types roadsim cannot read as numbers: timestamp, date, decimal128, float16, struct and
list, and 8- and 16-bit integers (int8, int16, uint8, uint16: a logger's status or gear
columns), which it does not read. A table's other columns are ignored, so reading t, u_fl
and u_fr must succeed; asking for one of the extra columns is an error naming it."""
import datetime

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

n = 20
t = np.arange(n) * 1e-3
table = pa.table(
    {
        "t": pa.array(t, pa.float64()),
        "u_fl": pa.array(np.sin(3 * t), pa.float64()),
        "u_fr": pa.array(np.cos(5 * t), pa.float64()),
        "count": pa.array(np.arange(n), pa.int32()),
        "wall_clock": pa.array([i * 1000 for i in range(n)], pa.timestamp("us")),
        "day": pa.array([datetime.date(2020, 1, 1)] * n),
        "price": pa.array([0] * n, pa.decimal128(10, 3)),
        "half": pa.array(np.zeros(n, np.float16), pa.float16()),
        "meta": pa.array([{"a": 1}] * n),
        "tags": pa.array([[1, 2]] * n),
        "gear": pa.array(np.arange(n) % 5, pa.int8()),
        "status": pa.array(np.arange(n), pa.int16()),
        "flags": pa.array(np.arange(n), pa.uint8()),
        "counts16": pa.array(np.arange(n), pa.uint16()),
    }
)
pq.write_table(table, "tests/data/parquet_types.parquet")
