//! Why a sweep spec, a shard merge or a sweep table was refused.

use crate::scenario::ScenarioError;
use std::fmt;

/// Why a sweep spec, a shard argument or a merge was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum SweepError {
    /// The spec file was refused: unreadable, not valid TOML, or a value
    /// that makes no sense; the file, the field as a key path (`axes[1]`,
    /// `band_hz`, `map.z`) and why.
    Spec(ScenarioError),
    /// `--shard` is not `K/N` with `1 <= K <= N`.
    Shard {
        /// What was given.
        given: String,
    },
    /// A shard's CSV has no header row.
    EmptyShard {
        /// The shard (its file name).
        shard: String,
    },
    /// A shard's header differs from the first shard's.
    OtherColumns {
        /// The shard.
        shard: String,
    },
    /// A shard's row does not start with a case number.
    NoCaseNumber {
        /// The shard.
        shard: String,
        /// The row.
        row: String,
    },
    /// A case in more than one shard.
    CaseTwice {
        /// The case number.
        case: usize,
    },
    /// A case in no shard.
    CaseMissing {
        /// The case number.
        case: usize,
    },
    /// The shards hold another number of cases than the spec.
    CaseCount {
        /// Cases the shards hold.
        held: usize,
        /// Cases of the spec.
        expected: usize,
    },
}

impl From<ScenarioError> for SweepError {
    fn from(e: ScenarioError) -> Self {
        Self::Spec(e)
    }
}

impl fmt::Display for SweepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Spec(e) => write!(f, "{e}"),
            Self::Shard { given } => {
                write!(f, "`{given}`: expected K/N with 1 <= K <= N, e.g. 2/8")
            }
            Self::EmptyShard { shard } => write!(f, "{shard}: empty"),
            Self::OtherColumns { shard } => write!(
                f,
                "{shard}: its columns differ from the first shard's (another spec?)"
            ),
            Self::NoCaseNumber { shard, row } => {
                write!(f, "{shard}: a row without a case number: {row}")
            }
            Self::CaseTwice { case } => write!(f, "case {case} is in more than one shard"),
            Self::CaseMissing { case } => write!(f, "case {case} is missing (no shard holds it)"),
            Self::CaseCount { held, expected } => {
                write!(f, "the shards hold {held} cases, the spec has {expected}")
            }
        }
    }
}

impl std::error::Error for SweepError {}

/// Why a CSV is not the table of a sweep spec
/// ([`Table::from_csv`](super::Table::from_csv)).
#[derive(Clone, Debug, PartialEq)]
pub enum TableError {
    /// No header row.
    Empty,
    /// The header does not name the spec's columns, in order.
    Header {
        /// The header row read.
        header: String,
        /// The spec's columns, as a CSV header.
        columns: String,
    },
    /// A row with another number of fields than the header.
    Fields {
        /// The row, from 1 (the first after the header).
        row: usize,
        /// Its fields.
        fields: usize,
        /// The header's.
        columns: usize,
    },
    /// A field that does not read as its column's kind.
    Cell {
        /// The row, from 1.
        row: usize,
        /// The column's name.
        column: String,
        /// The field as read.
        text: String,
        /// The column's kind.
        kind: super::Kind,
    },
}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "empty: no header row"),
            Self::Header { header, columns } => {
                write!(
                    f,
                    "the header `{header}` is not the spec's columns `{columns}`"
                )
            }
            Self::Fields {
                row,
                fields,
                columns,
            } => write!(f, "row {row}: {fields} fields, the header has {columns}"),
            Self::Cell {
                row,
                column,
                text,
                kind,
            } => write!(f, "row {row}, column `{column}`: `{text}` is not {kind:?}"),
        }
    }
}

impl std::error::Error for TableError {}
