//! Parquet files (Apache's `parquet` crate, its low-level column writer,
//! uncompressed): a run's samples with the CSV's columns, and a sweep's
//! table. pandas (`read_parquet`), polars and R (`arrow::read_parquet`) read
//! them as they are.
//!
//! A run's samples are written as they come, one row group per
//! [`ROW_GROUP`] samples, so a run of any length holds one group.

use crate::engine::{Sample, StatusCode};
use crate::output::{sample_numbers, SampleSink, CSV_COLUMNS};
use crate::sweep::{Cell, Kind, Table};
use parquet::basic::{ConvertedType, Repetition, Type as Physical};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::errors::ParquetError;
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::types::{ColumnPath, Type as SchemaType};
use std::fs::File;
use std::io;
use std::path::Path;
use std::sync::Arc;

/// Samples per row group of a run file.
pub const ROW_GROUP: usize = 1 << 16;

fn io_err(e: ParquetError) -> io::Error {
    io::Error::other(e.to_string())
}

/// One column of a schema: name (any UTF-8, key paths with dots and
/// brackets included), physical type, and whether it may be null.
struct Column<'a> {
    name: &'a str,
    physical: Physical,
    optional: bool,
    /// Dictionary-encoded (few distinct values) or plain.
    dictionary: bool,
}

/// A file at `path` with the columns `columns` under the message `message`.
/// The schema is built as types, not parsed from text, so the names are
/// taken as they are.
fn writer(
    path: &Path,
    message: &str,
    columns: &[Column],
) -> io::Result<SerializedFileWriter<File>> {
    let fields = columns
        .iter()
        .map(|c| {
            let b = SchemaType::primitive_type_builder(c.name, c.physical).with_repetition(
                if c.optional {
                    Repetition::OPTIONAL
                } else {
                    Repetition::REQUIRED
                },
            );
            let b = if c.physical == Physical::BYTE_ARRAY {
                b.with_converted_type(ConvertedType::UTF8)
            } else {
                b
            };
            b.build().map(Arc::new)
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(io_err)?;
    let schema = SchemaType::group_type_builder(message)
        .with_fields(fields)
        .build()
        .map_err(io_err)?;
    let props = columns
        .iter()
        .filter(|c| !c.dictionary)
        .fold(WriterProperties::builder(), |b, c| {
            b.set_column_dictionary_enabled(ColumnPath::from(c.name), false)
        });
    let props = Arc::new(props.build());
    SerializedFileWriter::new(File::create(path)?, Arc::new(schema), props).map_err(io_err)
}

/// The columns of a run that change only at events (references, the
/// feedforward cut-off, the status): dictionary-encoded. The others are
/// measurements and controller states that almost never repeat a value;
/// they are written plain, as hashing every value into a dictionary
/// costs more than the run.
const RUN_DICTIONARY_COLUMNS: [&str; 4] = ["p_r_pu", "q_r_pu", "f_ff_hz", "status"];

/// A run's samples as Parquet: the [`CSV_COLUMNS`], numbers as `DOUBLE`,
/// `status` as a UTF-8 string.
pub struct ParquetWriter {
    file: Option<SerializedFileWriter<File>>,
    numbers: Vec<Vec<f64>>,
    status: Vec<ByteArray>,
    /// The last status and its string (shared by the rows that repeat it).
    last_status: Option<(StatusCode, ByteArray)>,
}

impl ParquetWriter {
    /// Creates the file at `path`.
    pub fn create(path: &Path) -> io::Result<Self> {
        let n = CSV_COLUMNS.len() - 1;
        let columns: Vec<Column> = CSV_COLUMNS
            .iter()
            .enumerate()
            .map(|(i, name)| Column {
                name,
                physical: if i < n {
                    Physical::DOUBLE
                } else {
                    Physical::BYTE_ARRAY
                },
                optional: false,
                dictionary: RUN_DICTIONARY_COLUMNS.contains(name),
            })
            .collect();
        Ok(Self {
            file: Some(writer(path, "run", &columns)?),
            numbers: vec![Vec::with_capacity(ROW_GROUP); n],
            status: Vec::with_capacity(ROW_GROUP),
            last_status: None,
        })
    }

    fn flush_group(&mut self) -> io::Result<()> {
        let Some(file) = self.file.as_mut() else {
            return Ok(());
        };
        if self.status.is_empty() {
            return Ok(());
        }
        let mut rg = file.next_row_group().map_err(io_err)?;
        let mut i = 0;
        while let Some(mut col) = rg.next_column().map_err(io_err)? {
            if i < self.numbers.len() {
                col.typed::<DoubleType>()
                    .write_batch(&self.numbers[i], None, None)
                    .map_err(io_err)?;
            } else {
                col.typed::<ByteArrayType>()
                    .write_batch(&self.status, None, None)
                    .map_err(io_err)?;
            }
            col.close().map_err(io_err)?;
            i += 1;
        }
        rg.close().map_err(io_err)?;
        self.numbers.iter_mut().for_each(Vec::clear);
        self.status.clear();
        Ok(())
    }
}

impl SampleSink for ParquetWriter {
    fn write(&mut self, s: &Sample) -> io::Result<()> {
        for (col, x) in self.numbers.iter_mut().zip(sample_numbers(s)) {
            col.push(x);
        }
        let status = match &self.last_status {
            Some((code, name)) if *code == s.status => name.clone(),
            _ => {
                let name = ByteArray::from(s.status.name());
                self.last_status = Some((s.status, name.clone()));
                name
            }
        };
        self.status.push(status);
        if self.status.len() >= ROW_GROUP {
            self.flush_group()?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> io::Result<()> {
        self.flush_group()?;
        if let Some(f) = self.file.take() {
            f.close().map_err(io_err)?;
        }
        Ok(())
    }
}

/// Writes a sweep's table as Parquet, every column `OPTIONAL` (an empty CSV
/// field is a null): `INT64`, `DOUBLE`, `BOOLEAN` or a UTF-8 string. Column
/// names are the CSV's, key paths as they are (`converter.f_ff_hz`,
/// `events[1].t_s`): Parquet takes any UTF-8 name, and pandas, polars and
/// pyarrow read them back unchanged.
pub fn write_table(table: &Table, path: &Path) -> io::Result<()> {
    let columns: Vec<Column> = table
        .columns
        .iter()
        .map(|(name, kind)| Column {
            name,
            physical: match kind {
                Kind::Int => Physical::INT64,
                Kind::Float => Physical::DOUBLE,
                Kind::Bool => Physical::BOOLEAN,
                Kind::Text => Physical::BYTE_ARRAY,
            },
            optional: true,
            dictionary: true,
        })
        .collect();
    let mut file = writer(path, "sweep", &columns)?;
    let mut rg = file.next_row_group().map_err(io_err)?;
    let mut c = 0;
    while let Some(mut col) = rg.next_column().map_err(io_err)? {
        let cells = table.rows.iter().map(|r| &r[c]);
        let def: Vec<i16> = cells.clone().map(|x| i16::from(*x != Cell::Null)).collect();
        let res = match table.columns[c].1 {
            Kind::Int => {
                let v: Vec<i64> = cells
                    .filter_map(|x| if let Cell::Int(i) = x { Some(*i) } else { None })
                    .collect();
                col.typed::<Int64Type>().write_batch(&v, Some(&def), None)
            }
            Kind::Float => {
                let v: Vec<f64> = cells
                    .filter_map(|x| {
                        if let Cell::Float(f) = x {
                            Some(*f)
                        } else {
                            None
                        }
                    })
                    .collect();
                col.typed::<DoubleType>().write_batch(&v, Some(&def), None)
            }
            Kind::Bool => {
                let v: Vec<bool> = cells
                    .filter_map(|x| {
                        if let Cell::Bool(b) = x {
                            Some(*b)
                        } else {
                            None
                        }
                    })
                    .collect();
                col.typed::<BoolType>().write_batch(&v, Some(&def), None)
            }
            Kind::Text => {
                let v: Vec<ByteArray> = cells
                    .filter_map(|x| {
                        if let Cell::Text(s) = x {
                            Some(ByteArray::from(s.as_str()))
                        } else {
                            None
                        }
                    })
                    .collect();
                col.typed::<ByteArrayType>()
                    .write_batch(&v, Some(&def), None)
            }
        };
        res.map_err(io_err)?;
        col.close().map_err(io_err)?;
        c += 1;
    }
    rg.close().map_err(io_err)?;
    file.close().map_err(io_err)?;
    Ok(())
}

/// Reads a Parquet file into a [`Table`] (columns as stored; the kinds from
/// the physical types: `INT64`, `DOUBLE`, `BOOLEAN`, anything else as
/// text).
pub fn read_table(path: &Path) -> io::Result<Table> {
    let reader = SerializedFileReader::new(File::open(path)?).map_err(io_err)?;
    let columns: Vec<(String, Kind)> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| {
            use parquet::basic::Type;
            let kind = match c.physical_type() {
                Type::INT64 | Type::INT32 => Kind::Int,
                Type::DOUBLE | Type::FLOAT => Kind::Float,
                Type::BOOLEAN => Kind::Bool,
                _ => Kind::Text,
            };
            (c.name().to_owned(), kind)
        })
        .collect();
    let mut rows = Vec::new();
    for row in reader.get_row_iter(None).map_err(io_err)? {
        let row = row.map_err(io_err)?;
        rows.push(
            row.get_column_iter()
                .map(|(_, f)| match f {
                    Field::Long(i) => Cell::Int(*i),
                    Field::Int(i) => Cell::Int(i64::from(*i)),
                    Field::Double(x) => Cell::Float(*x),
                    Field::Float(x) => Cell::Float(f64::from(*x)),
                    Field::Bool(b) => Cell::Bool(*b),
                    Field::Str(s) => Cell::Text(s.clone()),
                    Field::Null => Cell::Null,
                    other => Cell::Text(other.to_string()),
                })
                .collect(),
        );
    }
    Ok(Table { columns, rows })
}

/// Joins the Parquet tables of a sweep's shards in case order (the first
/// column) into `out`: the table the unsharded sweep writes. Shards with
/// other columns are refused.
pub fn merge_parquet(shards: &[impl AsRef<Path>], out: &Path) -> io::Result<()> {
    let mut merged = Table::default();
    for (i, p) in shards.iter().enumerate() {
        let t = read_table(p.as_ref())?;
        if i > 0 && t.columns != merged.columns {
            return Err(io::Error::other(format!(
                "{}: its columns differ from the first shard's",
                p.as_ref().display()
            )));
        }
        merged.columns = t.columns;
        merged.rows.extend(t.rows);
    }
    merged.rows.sort_by_key(|r| match r.first() {
        Some(Cell::Int(i)) => *i,
        _ => i64::MAX,
    });
    write_table(&merged, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::StatusCode;

    fn scratch(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("plant-sim-columnar-{}-{name}", std::process::id()))
    }

    #[test]
    fn run_samples_read_back_with_the_csv_columns_and_values() {
        let path = scratch("run.parquet");
        let mut w = Box::new(ParquetWriter::create(&path).unwrap());
        let n = ROW_GROUP + 7; // two row groups
        for k in 0..n {
            let s = Sample {
                t_s: k as f64 * 250e-6,
                p_pu: 0.5 + 1e-3 * k as f64,
                f_ff_hz: f64::INFINITY,
                status: if k % 2 == 0 {
                    StatusCode::Running
                } else {
                    StatusCode::LimitingCurrent
                },
                ..Sample::default()
            };
            w.write(&s).unwrap();
        }
        w.finish().unwrap();
        let t = read_table(&path).unwrap();
        let names: Vec<&str> = t.columns.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, CSV_COLUMNS.to_vec());
        assert_eq!(t.rows.len(), n);
        let (p, st, ff) = (
            t.column("p_pu").unwrap(),
            t.column("status").unwrap(),
            t.column("f_ff_hz").unwrap(),
        );
        let last = &t.rows[n - 1];
        assert_eq!(last[p], Cell::Float(0.5 + 1e-3 * (n - 1) as f64));
        assert_eq!(last[st], Cell::Text("running".into()));
        assert_eq!(t.rows[1][st], Cell::Text("limiting_current".into()));
        assert_eq!(last[ff], Cell::Float(f64::INFINITY));
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn a_table_with_nulls_reads_back_equal() {
        let t = Table {
            columns: vec![
                ("case".into(), Kind::Int),
                ("grid.scr".into(), Kind::Float),
                ("events[1].t_s".into(), Kind::Float),
                ("eigen_stable".into(), Kind::Bool),
                ("error".into(), Kind::Text),
            ],
            rows: vec![
                vec![
                    Cell::Int(0),
                    Cell::Float(2.5),
                    Cell::Float(3.5),
                    Cell::Bool(true),
                    Cell::Null,
                ],
                vec![
                    Cell::Int(1),
                    Cell::Null,
                    Cell::Float(4.0),
                    Cell::Null,
                    Cell::Text("no, \"x\"".into()),
                ],
            ],
        };
        let path = scratch("table.parquet");
        write_table(&t, &path).unwrap();
        let back = read_table(&path).unwrap();
        assert_eq!(back.rows, t.rows);
        assert_eq!(back.columns, t.columns);
        let _ = std::fs::remove_file(path);
    }
}
