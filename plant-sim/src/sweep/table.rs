//! A sweep's result as a typed table, and its CSV form.
//!
//! The CSV has a header row and one row per case; numbers are the shortest
//! decimal that reads back to the same `f64` (`zmij`), booleans `true` /
//! `false`, a missing value is an empty field, and text is quoted when it
//! holds a comma, a quote or a line break (RFC 4180).

use super::TableError;
use std::io::{self, Write};

/// What a column holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// An integer (the case number).
    Int,
    /// A number.
    Float,
    /// A yes/no.
    Bool,
    /// Text.
    Text,
}

/// One value; `Null` where a case has none (an analysis that failed or
/// was not asked for).
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    /// An integer.
    Int(i64),
    /// A number.
    Float(f64),
    /// A yes/no.
    Bool(bool),
    /// Text.
    Text(String),
    /// No value.
    Null,
}

/// Named, typed columns and rows of cells.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Column names and kinds, in order.
    pub columns: Vec<(String, Kind)>,
    /// Rows, each with one cell per column.
    pub rows: Vec<Vec<Cell>>,
}

impl Table {
    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|(n, _)| n == name)
    }

    /// Reads back the CSV that [`write_csv`](Self::write_csv) wrote of a
    /// table with the columns `columns`: the header must name them, in
    /// order; each field is read as its column's kind (an empty field is
    /// [`Cell::Null`]). The error names the record and the field.
    pub fn from_csv(text: &str, columns: Vec<(String, Kind)>) -> Result<Self, TableError> {
        let records = csv_records(text);
        let Some((header, body)) = records.split_first() else {
            return Err(TableError::Empty);
        };
        let names = split_csv_record(header);
        if names
            .iter()
            .map(String::as_str)
            .ne(columns.iter().map(|(n, _)| n.as_str()))
        {
            return Err(TableError::Header {
                header: (*header).to_owned(),
                columns: columns
                    .iter()
                    .map(|(n, _)| quoted(n))
                    .collect::<Vec<_>>()
                    .join(","),
            });
        }
        let rows = body
            .iter()
            .enumerate()
            .map(|(i, record)| {
                let fields = split_csv_record(record);
                if fields.len() != columns.len() {
                    return Err(TableError::Fields {
                        row: i + 1,
                        fields: fields.len(),
                        columns: columns.len(),
                    });
                }
                fields
                    .into_iter()
                    .zip(&columns)
                    .map(|(f, (name, kind))| {
                        let bad = || TableError::Cell {
                            row: i + 1,
                            column: name.clone(),
                            text: f.clone(),
                            kind: *kind,
                        };
                        Ok(match kind {
                            _ if f.is_empty() => Cell::Null,
                            Kind::Int => Cell::Int(f.parse().map_err(|_| bad())?),
                            Kind::Float => Cell::Float(f.parse().map_err(|_| bad())?),
                            Kind::Bool => Cell::Bool(f.parse().map_err(|_| bad())?),
                            Kind::Text => Cell::Text(f),
                        })
                    })
                    .collect()
            })
            .collect::<Result<_, TableError>>()?;
        Ok(Self { columns, rows })
    }

    /// Writes the header row.
    pub fn write_csv_header(&self, w: &mut impl Write) -> io::Result<()> {
        let names: Vec<String> = self.columns.iter().map(|(n, _)| quoted(n)).collect();
        writeln!(w, "{}", names.join(","))
    }

    /// Writes the table as CSV.
    pub fn write_csv(&self, w: &mut impl Write) -> io::Result<()> {
        self.write_csv_header(w)?;
        for row in &self.rows {
            write_csv_row(w, row)?;
        }
        w.flush()
    }
}

/// Writes one row of cells.
pub fn write_csv_row(w: &mut impl Write, row: &[Cell]) -> io::Result<()> {
    let mut buf = zmij::Buffer::new();
    for (i, c) in row.iter().enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        match c {
            Cell::Int(x) => write!(w, "{x}")?,
            Cell::Float(x) => w.write_all(buf.format(*x).as_bytes())?,
            Cell::Bool(b) => write!(w, "{b}")?,
            Cell::Text(s) => w.write_all(quoted(s).as_bytes())?,
            Cell::Null => {}
        }
    }
    w.write_all(b"\n")
}

fn quoted(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// Splits one CSV record (as [`write_csv_row`] writes it) into its fields,
/// unquoted.
pub fn split_csv_record(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut in_quotes = false;
    while let Some(c) = chars.next() {
        match (c, in_quotes) {
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            ('"', true) => in_quotes = false,
            ('"', false) if field.is_empty() => in_quotes = true,
            (',', false) => out.push(std::mem::take(&mut field)),
            (c, _) => field.push(c),
        }
    }
    out.push(field);
    out
}

/// The records of CSV text: lines, except that a line break inside quotes
/// continues the record.
pub fn csv_records(text: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut start = 0;
    let mut in_quotes = false;
    for (i, c) in text.char_indices() {
        match c {
            '"' => in_quotes = !in_quotes,
            '\n' if !in_quotes => {
                out.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if start < text.len() {
        out.push(&text[start..]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_rows_quote_text_and_split_back() {
        let row = vec![
            Cell::Int(3),
            Cell::Float(0.1),
            Cell::Bool(true),
            Cell::Text("a, \"b\"\nc".into()),
            Cell::Null,
        ];
        let mut buf = Vec::new();
        write_csv_row(&mut buf, &row).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let records = csv_records(&text);
        assert_eq!(records.len(), 1);
        assert_eq!(
            split_csv_record(records[0]),
            vec!["3", "0.1", "true", "a, \"b\"\nc", ""]
        );
    }
}
