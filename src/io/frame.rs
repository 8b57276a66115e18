//! The polars side of `io`: bytes → `DataFrame` → numeric columns, and columns → bytes.
//!
//! Polars' own error messages can span several lines; they are collapsed to one line here
//! and the caller adds the file name.

use polars::prelude::*;
use std::io::Cursor;

/// Collapses a (possibly multi-line) message to one line.
pub(crate) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The file formats `io` reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Format {
    /// Comma-separated text with a header row.
    Csv,
    /// Apache Parquet.
    Parquet,
}

/// The format of `path` by its extension (case-insensitive), or an error message.
pub(crate) fn format_of(path: &std::path::Path) -> Result<Format, String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("csv") => Ok(Format::Csv),
        Some("parquet") | Some("pq") => Ok(Format::Parquet),
        Some(other) => Err(format!(
            "unsupported file type '.{other}' (expected .csv or .parquet)"
        )),
        None => Err("no file extension (expected .csv or .parquet)".into()),
    }
}

/// Parses CSV bytes (already structure-checked, `columns` fields per row) into a data frame.
///
/// Fast path: every column parsed directly as `Float64` (polars' correctly rounded float
/// parser). If any cell is not a plain number (a text column, `Infinity`, padded numbers),
/// the file is parsed again with full type inference, and if that fails too, as text, so
/// the caller can name the cell.
pub(crate) fn read_csv(bytes: Vec<u8>, columns: usize) -> Result<DataFrame, String> {
    let options = || {
        CsvReadOptions::default()
            .with_has_header(true)
            .with_raise_if_empty(true)
    };
    let fast = options()
        .with_dtype_overwrite(Some(Arc::new(vec![DataType::Float64; columns])))
        .into_reader_with_file_handle(Cursor::new(bytes.as_slice()))
        .finish();
    if let Ok(df) = fast {
        return Ok(df);
    }
    let inferred = options()
        .with_infer_schema_length(None)
        .into_reader_with_file_handle(Cursor::new(bytes.as_slice()))
        .finish();
    if let Ok(df) = inferred {
        return Ok(df);
    }
    // Inference can still fail on a cell that looks numeric to it but is not (digits of
    // another script, `١٢`): read every column as text, so the caller names the cell's row.
    options()
        .with_dtype_overwrite(Some(Arc::new(vec![DataType::String; columns])))
        .into_reader_with_file_handle(Cursor::new(bytes))
        .finish()
        .map_err(|e| one_line(&e.to_string()))
}

/// Parses Parquet bytes into a data frame of the columns that can hold numbers (integer,
/// float, text, null), and lists the others (`name`, why it is not read) — timestamps,
/// dates, decimals, nested types, 8- and 16-bit integers, ... — which are left unread: a
/// table's other columns are ignored, and these are not read as numbers.
pub(crate) fn read_parquet(bytes: Vec<u8>) -> Result<(DataFrame, Vec<(String, String)>), String> {
    let bad = |e: PolarsError| match e {
        // The file is valid, but polars reads no frame with two columns of one name.
        PolarsError::Duplicate(m) => format!(
            "two columns have the same name ({}): rename one to read the file",
            one_line(&m)
        ),
        e => format!("not a valid Parquet file ({})", one_line(&e.to_string())),
    };
    let mut reader = ParquetReader::new(Cursor::new(bytes));
    let schema = reader.schema().map_err(bad)?;
    let mut keep = Vec::new();
    let mut skipped = Vec::new();
    for (i, (name, field)) in schema.iter().enumerate() {
        use ArrowDataType as A;
        match field.dtype() {
            // 8- and 16-bit integers have no polars series type in this build (its
            // `dtype-i8`… features would rebuild polars): listed with their own reason.
            A::Int8 | A::Int16 | A::UInt8 | A::UInt16 => skipped.push((
                name.to_string(),
                format!(
                    "8- and 16-bit integer columns are not read (type {:?}); store it as 32- \
                     or 64-bit integers or as floats",
                    field.dtype()
                ),
            )),
            A::Null
            | A::Int32
            | A::Int64
            | A::UInt32
            | A::UInt64
            | A::Float32
            | A::Float64
            | A::Utf8
            | A::LargeUtf8
            | A::Utf8View => keep.push(i),
            other => skipped.push((name.to_string(), format!("not numeric (type {other:?})"))),
        }
    }
    let df = reader.with_projection(Some(keep)).finish().map_err(bad)?;
    Ok((df, skipped))
}

/// A column as `f64` values, or why it is not one.
pub(crate) enum Numeric {
    /// Every value is a number.
    Values(Vec<f64>),
    /// The column's type is not numeric (the type's name).
    WrongType(String),
    /// A value at this 0-based row is missing or not a number (row, the text).
    BadValue(usize, Option<String>),
}

/// Converts one polars column to `f64`: integer and float columns directly, text columns
/// when every cell parses as a number (surrounding white space allowed).
pub(crate) fn to_f64(col: &Column) -> Numeric {
    let dtype = col.dtype();
    if !col.is_empty() && col.null_count() == col.len() {
        return Numeric::WrongType("empty column, no values".into());
    }
    if dtype.is_primitive_numeric() {
        let cast = match col.cast(&DataType::Float64) {
            Ok(c) => c,
            Err(_) => return Numeric::WrongType(dtype.to_string()),
        };
        let ca = match cast.f64() {
            Ok(ca) => ca,
            Err(_) => return Numeric::WrongType(dtype.to_string()),
        };
        let mut out = Vec::with_capacity(ca.len());
        for (i, v) in ca.iter().enumerate() {
            match v {
                Some(v) => out.push(v),
                None => return Numeric::BadValue(i, None),
            }
        }
        Numeric::Values(out)
    } else if let DataType::String = dtype {
        let ca = match col.str() {
            Ok(ca) => ca,
            Err(_) => return Numeric::WrongType(dtype.to_string()),
        };
        let mut out = Vec::with_capacity(ca.len());
        let mut first_missing = None;
        for (i, v) in ca.iter().enumerate() {
            match v {
                Some(s) => match s.trim().parse::<f64>() {
                    Ok(x) => out.push(x),
                    // Text wins over a missing cell: the column is not a number column.
                    Err(_) => return Numeric::BadValue(i, Some(s.to_string())),
                },
                None => {
                    first_missing.get_or_insert(i);
                }
            }
        }
        match first_missing {
            Some(_) if out.is_empty() => Numeric::WrongType("empty column, no values".into()),
            Some(i) => Numeric::BadValue(i, None),
            None => Numeric::Values(out),
        }
    } else if let DataType::Null = dtype {
        Numeric::WrongType("empty column, no values".into())
    } else {
        Numeric::WrongType(dtype.to_string())
    }
}

/// Encodes equal-length named columns (numbers or text) as CSV (shortest round-trip float
/// text, `\n` line ends, header row, text quoted where needed) or as Parquet (uncompressed,
/// one row group; text as UTF-8 strings).
pub(crate) fn encode(
    format: Format,
    columns: &[(&str, super::Cells<'_>)],
) -> Result<Vec<u8>, String> {
    let height = columns.first().map_or(0, |(_, c)| c.len());
    let cols: Vec<Column> = columns
        .iter()
        .map(|(name, data)| match data {
            super::Cells::Numbers(v) => Column::new((*name).into(), *v),
            super::Cells::Text(v) => Column::new((*name).into(), *v),
            super::Cells::Flags(v) => Column::new((*name).into(), *v),
        })
        .collect();
    let mut df = DataFrame::new(height, cols).map_err(|e| one_line(&e.to_string()))?;
    let mut buf = Vec::new();
    match format {
        Format::Csv => CsvWriter::new(&mut buf)
            .include_header(true)
            .with_line_terminator("\n".into())
            .n_threads(1)
            .finish(&mut df)
            .map_err(|e| one_line(&e.to_string()))?,
        Format::Parquet => {
            ParquetWriter::new(&mut buf)
                .with_compression(ParquetCompression::Uncompressed)
                .set_parallel(false)
                .finish(&mut df)
                .map_err(|e| one_line(&e.to_string()))?;
        }
    }
    Ok(buf)
}
