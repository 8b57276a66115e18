//! CSV structure checks done before polars parses the bytes: empty or binary files, the
//! header, and ragged or blank rows, each reported with its 1-based data row and file line.

/// The outcome of scanning a CSV file's structure.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct CsvLayout {
    /// Header names, unquoted, in file order.
    pub header: Vec<String>,
    /// Number of data rows (trailing blank lines excluded).
    pub rows: usize,
    /// Byte offset where the CSV text starts (after a UTF-8 byte-order mark, if any).
    pub start: usize,
    /// Byte offset just past the last non-blank record (trailing blank lines excluded).
    pub end: usize,
    /// Byte offset just past the header record (its line end not included).
    pub header_end: usize,
}

/// The first repeated header name: `(name, first column, repeated column)`, 1-based.
pub(crate) fn duplicate(names: &[String]) -> Option<(&str, usize, usize)> {
    names.iter().enumerate().find_map(|(i, name)| {
        names[..i]
            .iter()
            .position(|n| n == name)
            .map(|p| (name.as_str(), p + 1, i + 1))
    })
}

/// `name` as one CSV field (quoted when it holds a comma, a quote or a line end).
pub(crate) fn field(name: &str) -> String {
    if name.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", name.replace('"', "\"\""))
    } else {
        name.to_string()
    }
}

/// One record: its field count (0 for a blank line), the 1-based line it starts on, and
/// where it ends.
struct Record {
    fields: usize,
    line: usize,
    /// Byte offset (in the text) of the record's terminating newline, or the text's end.
    end: usize,
}

/// Splits CSV text into records, honouring double-quoted fields (which may contain commas,
/// doubled quotes and newlines). Only field counts are kept (no allocation per field). A
/// quote that is never closed is an error naming the line it opens on (it would otherwise
/// swallow the rest of the file into one field).
fn records(text: &str) -> Result<Vec<Record>, String> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut fields = 1usize;
    let mut in_quotes = false;
    let mut has_content = false;
    let mut line = 1usize;
    let mut start_line = 1usize;
    let mut quote_line = 0usize;
    // The first quoted field that runs past its line: when the file ends inside quotes, the
    // culprit is most likely there (a later `"ok"` would otherwise take the blame).
    let mut first_spanning = None;
    let mut i = 0usize;
    while i < bytes.len() {
        let b = bytes[i];
        if in_quotes {
            match b {
                b'"' if bytes.get(i + 1) == Some(&b'"') => i += 1,
                b'"' => in_quotes = false,
                b'\n' => {
                    line += 1;
                    first_spanning.get_or_insert(quote_line);
                }
                _ => {}
            }
            i += 1;
            continue;
        }
        match b {
            b'"' => {
                in_quotes = true;
                quote_line = line;
                has_content = true;
            }
            b',' => {
                fields += 1;
                has_content = true;
            }
            b'\n' => {
                out.push(Record {
                    fields: if has_content { fields } else { 0 },
                    line: start_line,
                    end: i,
                });
                fields = 1;
                has_content = false;
                line += 1;
                start_line = line;
            }
            b'\r' | b' ' | b'\t' => {}
            _ => has_content = true,
        }
        i += 1;
    }
    if in_quotes {
        return Err(format!(
            "line {}: a '\"' opens a quoted field that is never closed",
            first_spanning.unwrap_or(quote_line)
        ));
    }
    if has_content {
        out.push(Record {
            fields,
            line: start_line,
            end: bytes.len(),
        });
    }
    Ok(out)
}

/// Splits the header line (no newline) into trimmed, unquoted names.
fn header_names(line: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut field = String::new();
    let mut in_quotes = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if in_quotes && chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            '"' => in_quotes = !in_quotes,
            ',' if !in_quotes => names.push(std::mem::take(&mut field).trim().to_string()),
            _ => field.push(c),
        }
    }
    names.push(field.trim().to_string());
    names
}

/// Checks the structure of a CSV file's text (already made UTF-8 by the caller). Errors are
/// one line (without the file name, which the caller adds): empty file, binary content,
/// a missing header, an unclosed quote, blank rows between data rows, and rows whose field
/// count differs from the header's. Repeated header names are the caller's to judge
/// ([`duplicate`]): only a column a command reads must be unique.
pub(crate) fn scan(file: &str) -> Result<CsvLayout, String> {
    let start = if file.starts_with('\u{FEFF}') { 3 } else { 0 };
    let text = &file[start..];
    if text.bytes().all(|b| b.is_ascii_whitespace()) {
        return Err("empty file (no header and no data)".into());
    }
    if let Some(pos) = text.bytes().position(|b| b == 0) {
        return Err(format!(
            "not a CSV text file (binary data: NUL byte at byte offset {})",
            pos + start
        ));
    }
    if let Some(pos) = text
        .bytes()
        .position(|b| b.is_ascii_control() && !matches!(b, b'\n' | b'\r' | b'\t'))
    {
        return Err(format!(
            "not a CSV text file (binary data: control byte at byte offset {})",
            pos + start
        ));
    }
    let mut recs = records(text)?;
    // Trailing blank lines are harmless.
    while recs.last().is_some_and(|r| r.fields == 0) {
        recs.pop();
    }
    let mut iter = recs.into_iter();
    let header = match iter.next() {
        Some(h) if h.fields > 0 => h,
        Some(h) => {
            return Err(format!(
                "line {}: blank line where the header was expected",
                h.line
            ))
        }
        None => return Err("empty file (no header and no data)".into()),
    };
    let names = header_names(text.get(..header.end).unwrap_or_default());
    let mut rows = 0usize;
    let mut end = header.end;
    for (i, rec) in iter.enumerate() {
        let row = i + 1;
        if rec.fields == 0 {
            return Err(format!(
                "row {row} (line {}): blank line between data rows",
                rec.line
            ));
        }
        if rec.fields != names.len() {
            return Err(format!(
                "row {row} (line {}): {} fields but the header has {} columns (mismatched lengths)",
                rec.line,
                rec.fields,
                names.len()
            ));
        }
        rows = row;
        end = rec.end;
    }
    Ok(CsvLayout {
        header: names,
        rows,
        start,
        end: end + start,
        header_end: header.end + start,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scans_quoted_fields_and_crlf() {
        let l = scan("\"t\",\"a,b\"\r\n0,\"1\"\r\n1,2\r\n\r\n").unwrap();
        assert_eq!(l.header, vec!["t".to_string(), "a,b".to_string()]);
        assert_eq!(l.rows, 2);
    }

    #[test]
    fn reports_ragged_row_with_line() {
        let e = scan("t,a\n0,1\n1\n2,3\n").unwrap_err();
        assert!(e.contains("row 2 (line 3)"), "{e}");
    }

    #[test]
    fn reports_interior_blank_line() {
        let e = scan("t,a\n0,1\n\n2,3\n").unwrap_err();
        assert!(e.contains("row 2 (line 3)"), "{e}");
    }

    #[test]
    fn unclosed_quote_names_its_line() {
        let e = scan("t,a\n0,1\n1,\"2\n2,3\n").unwrap_err();
        assert!(
            e.starts_with("line 3:") && e.contains("never closed"),
            "{e}"
        );
        // A stray quote in the header used to swallow the file ("header but no data rows").
        let e = scan("t,\"u_fl\n0,1\n1,2\n").unwrap_err();
        assert!(e.starts_with("line 1:"), "{e}");
        // A later, well-formed quoted field does not take the blame.
        let e = scan("t,a,n\n0,1,\"abc\n1,2,x\n2,3,\"ok\"\n3,4,y\n").unwrap_err();
        assert!(e.starts_with("line 2:"), "{e}");
    }

    #[test]
    fn bom_is_skipped() {
        let l = scan("\u{FEFF}t,a\n0,1\n").unwrap();
        assert_eq!(l.start, 3);
        assert_eq!(l.header[0], "t");
    }
}
