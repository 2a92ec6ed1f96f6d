//! A table of named, typed, nullable columns: built from rows of `(name, cell)` pairs,
//! written as CSV (and Parquet), read back from its CSV with the same types.

use std::collections::HashMap;

use serde_json::Value;

#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("csv line {line}: {reason}")]
    Csv { line: u64, reason: String },
    #[error("column {column}: {reason}")]
    Column { column: String, reason: String },
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[cfg(feature = "parquet")]
    #[error("parquet: {0}")]
    Parquet(#[from] parquet::errors::ParquetError),
}

/// A column's type, as pandas and Parquet see it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Int,
    Float,
    Bool,
    Text,
}

/// The columns of a job's cases table (`GET /v1/jobs/{id}/cases.csv`, `hopper export cases`)
/// other than the case parameters, with their kinds, in the order they appear (the
/// parameters — every key of the case spec, the job's grid axes first, nested keys joined
/// by `.` — come after `wall_time_s`). Units in the names, as in the rest of the API: a0 in
/// cm²/s, a1 in cm/s, b1 in 1/cm (the paper's eqs 4.2–4.3); times since the Unix epoch in s.
pub const JOB_CASE_COLUMNS: &[(&str, Kind)] = &[
    ("case_id", Kind::Text),
    ("ord", Kind::Int),
    ("round", Kind::Int),
    ("refined", Kind::Bool),
    ("rank", Kind::Int),
    ("state", Kind::Text),
    ("attempts", Kind::Int),
    ("max_attempts", Kind::Int),
    ("wall_time_s", Kind::Float),
    ("mass_flow_g_s", Kind::Float),
    ("mass_flow_se_g_s", Kind::Float),
    ("a0_cm2_s", Kind::Float),
    ("a0_se_cm2_s", Kind::Float),
    ("a1_cm_s", Kind::Float),
    ("a1_se_cm_s", Kind::Float),
    ("b0", Kind::Float),
    ("b0_se", Kind::Float),
    ("b1_per_cm", Kind::Float),
    ("b1_se_per_cm", Kind::Float),
    ("r2_eq42", Kind::Float),
    ("r2_eq43", Kind::Float),
    ("fit_error", Kind::Text),
    ("mass_flow_rel_err", Kind::Float),
    ("within_tolerance", Kind::Bool),
    ("vr_rmse_cm_s", Kind::Float),
    ("vr_rel_rmse", Kind::Float),
    ("chi2_per_dof", Kind::Float),
    ("chi2_per_dof_se", Kind::Float),
    ("n_bins", Kind::Int),
    ("r_min_cm", Kind::Float),
    ("r_max_cm", Kind::Float),
    ("score", Kind::Float),
    ("steady", Kind::Bool),
    ("reentry_blocked", Kind::Bool),
    ("field_error", Kind::Text),
    ("error_kind", Kind::Text),
    ("error", Kind::Text),
    ("started_at_s", Kind::Float),
    ("finished_at_s", Kind::Float),
];

/// One cell. Non-finite floats are stored as `Null`, as the JSON API writes them (`null`).
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    Null,
    Int(i64),
    Float(f64),
    Bool(bool),
    Text(String),
}

impl Cell {
    /// A float, `Null` when absent or not finite.
    pub fn float(x: Option<f64>) -> Cell {
        match x {
            Some(v) if v.is_finite() => Cell::Float(v),
            _ => Cell::Null,
        }
    }

    pub fn int(x: Option<i64>) -> Cell {
        x.map_or(Cell::Null, Cell::Int)
    }

    pub fn bool(x: Option<bool>) -> Cell {
        x.map_or(Cell::Null, Cell::Bool)
    }

    pub fn text(x: Option<&str>) -> Cell {
        x.map_or(Cell::Null, |s| Cell::Text(s.to_string()))
    }

    /// A JSON scalar as a cell: integers as `Int`, other numbers as `Float`; an array or
    /// object as its JSON text (flatten objects with [`flatten_json`] first).
    pub fn of_json(v: &Value) -> Cell {
        match v {
            Value::Null => Cell::Null,
            Value::Bool(b) => Cell::Bool(*b),
            Value::Number(n) => match n.as_i64() {
                Some(i) => Cell::Int(i),
                None => Cell::float(n.as_f64()),
            },
            Value::String(s) => Cell::Text(s.clone()),
            other => Cell::Text(other.to_string()),
        }
    }

    fn kind(&self) -> Option<Kind> {
        match self {
            Cell::Null => None,
            Cell::Int(_) => Some(Kind::Int),
            Cell::Float(_) => Some(Kind::Float),
            Cell::Bool(_) => Some(Kind::Bool),
            Cell::Text(_) => Some(Kind::Text),
        }
    }

    /// The cell as a column of `kind` holds it: an integer in a float column becomes a float,
    /// anything in a text column its text; other mixes are an error.
    fn coerce(self, kind: Kind) -> Result<Cell, String> {
        Ok(match (self, kind) {
            (Cell::Null, _) => Cell::Null,
            (Cell::Int(i), Kind::Float) => Cell::Float(i as f64),
            (c @ Cell::Int(_), Kind::Int)
            | (c @ Cell::Float(_), Kind::Float)
            | (c @ Cell::Bool(_), Kind::Bool)
            | (c @ Cell::Text(_), Kind::Text) => c,
            (c, Kind::Text) => Cell::Text(c.csv_text()),
            (c, k) => return Err(format!("a {:?} cell in a {k:?} column", c.kind())),
        })
    }

    /// The CSV text of a cell; the form says the type (see the crate's doc).
    fn csv_text(&self) -> String {
        match self {
            Cell::Null => String::new(),
            Cell::Int(i) => i.to_string(),
            // `{:?}` is the shortest text that reads back as the same f64, and always has a
            // decimal point or an exponent ("2.0", "1e-7"): never mistaken for an integer.
            Cell::Float(x) => format!("{x:?}"),
            Cell::Bool(b) => b.to_string(),
            Cell::Text(s) => s.clone(),
        }
    }
}

/// Flattens a JSON object into `(key, scalar)` pairs, nested keys joined by `.`
/// (`measure_targets.field_rel_se`), in the object's order.
pub fn flatten_json(prefix: &str, v: &Value, out: &mut Vec<(String, Cell)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten_json(&key, x, out);
            }
        }
        scalar => out.push((prefix.to_string(), Cell::of_json(scalar))),
    }
}

/// Named, typed, nullable columns; every row has a cell in every column.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    columns: Vec<String>,
    kinds: Vec<Kind>,
    rows: Vec<Vec<Cell>>,
}

impl Table {
    /// Builds a table from rows of `(column, cell)` pairs. Columns appear in the order they
    /// are first met; a row without a column has `Null` there. `known` fixes the kind of the
    /// columns it names; every other column's kind is inferred from its cells (integers and
    /// floats together make a float column, other mixes a text column, no values text).
    pub fn from_rows(
        rows: Vec<Vec<(String, Cell)>>,
        known: &[(&str, Kind)],
    ) -> Result<Table, TableError> {
        let mut columns: Vec<String> = Vec::new();
        let mut index: HashMap<String, usize> = HashMap::new();
        let mut sparse = Vec::with_capacity(rows.len());
        for row in rows {
            let mut cells = Vec::with_capacity(row.len());
            for (name, cell) in row {
                let i = *index.entry(name.clone()).or_insert_with(|| {
                    columns.push(name);
                    columns.len() - 1
                });
                cells.push((i, cell));
            }
            sparse.push(cells);
        }
        let mut dense: Vec<Vec<Cell>> = sparse
            .into_iter()
            .map(|cells| {
                let mut row = vec![Cell::Null; columns.len()];
                for (i, c) in cells {
                    row[i] = c;
                }
                row
            })
            .collect();
        let kinds: Vec<Kind> = (0..columns.len())
            .map(|j| {
                known_kind(known, &columns[j])
                    .unwrap_or_else(|| infer(dense.iter().filter_map(|r| r[j].kind())))
            })
            .collect();
        for row in &mut dense {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = std::mem::replace(cell, Cell::Null)
                    .coerce(kinds[j])
                    .map_err(|reason| TableError::Column {
                        column: columns[j].clone(),
                        reason,
                    })?;
            }
        }
        Ok(Table {
            columns,
            kinds,
            rows: dense,
        })
    }

    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    pub fn kinds(&self) -> &[Kind] {
        &self.kinds
    }

    pub fn rows(&self) -> &[Vec<Cell>] {
        &self.rows
    }

    /// The column's cells, top to bottom.
    pub fn column(&self, name: &str) -> Option<impl Iterator<Item = &Cell>> {
        let j = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(move |r| &r[j]))
    }

    /// The table as CSV (RFC 4180 quoting, a header line, empty cells for nulls).
    pub fn to_csv(&self) -> Result<String, TableError> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let csv_err = |e: csv::Error| TableError::Csv {
            line: 0,
            reason: e.to_string(),
        };
        w.write_record(&self.columns).map_err(csv_err)?;
        for row in &self.rows {
            w.write_record(row.iter().map(Cell::csv_text))
                .map_err(csv_err)?;
        }
        let bytes = w.into_inner().map_err(|e| TableError::Csv {
            line: 0,
            reason: e.to_string(),
        })?;
        String::from_utf8(bytes).map_err(|e| TableError::Csv {
            line: 0,
            reason: e.to_string(),
        })
    }

    /// Reads a table from CSV written by [`Table::to_csv`] (or by hand in that form): the
    /// kinds of `known` columns as given, the others inferred from the text as the crate's
    /// doc says. An error names the line.
    pub fn read_csv(text: &str, known: &[(&str, Kind)]) -> Result<Table, TableError> {
        let mut r = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_reader(text.as_bytes());
        let header = r.headers().map_err(|e| TableError::Csv {
            line: 1,
            reason: e.to_string(),
        })?;
        let columns: Vec<String> = header.iter().map(str::to_string).collect();
        let mut raw: Vec<Vec<String>> = Vec::new();
        for rec in r.records() {
            let rec = rec.map_err(|e| TableError::Csv {
                line: e.position().map_or(0, |p| p.line()),
                reason: e.to_string(),
            })?;
            raw.push(rec.iter().map(str::to_string).collect());
        }
        let kinds: Vec<Kind> = (0..columns.len())
            .map(|j| {
                known_kind(known, &columns[j]).unwrap_or_else(|| {
                    infer_text(raw.iter().map(|r| r[j].as_str()).filter(|s| !s.is_empty()))
                })
            })
            .collect();
        let mut rows = Vec::with_capacity(raw.len());
        for (i, rec) in raw.iter().enumerate() {
            let mut row = Vec::with_capacity(columns.len());
            for (j, s) in rec.iter().enumerate() {
                row.push(parse_cell(s, kinds[j]).map_err(|reason| TableError::Csv {
                    line: i as u64 + 2,
                    reason: format!("column {}: {reason}", columns[j]),
                })?);
            }
            rows.push(row);
        }
        Ok(Table {
            columns,
            kinds,
            rows,
        })
    }

    /// Writes the table as one Parquet row group: INT64, DOUBLE, BOOLEAN and UTF-8
    /// BYTE_ARRAY columns, all optional (nulls where the CSV is empty), uncompressed.
    #[cfg(feature = "parquet")]
    pub fn write_parquet<W: std::io::Write + Send>(&self, out: W) -> Result<(), TableError> {
        use parquet::basic::{LogicalType, Repetition, Type as Physical};
        use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
        use parquet::file::properties::WriterProperties;
        use parquet::file::writer::SerializedFileWriter;
        use parquet::schema::types::Type;
        use std::sync::Arc;

        let mut fields = Vec::with_capacity(self.columns.len());
        for (name, kind) in self.columns.iter().zip(&self.kinds) {
            let b = match kind {
                Kind::Int => Type::primitive_type_builder(name, Physical::INT64),
                Kind::Float => Type::primitive_type_builder(name, Physical::DOUBLE),
                Kind::Bool => Type::primitive_type_builder(name, Physical::BOOLEAN),
                Kind::Text => Type::primitive_type_builder(name, Physical::BYTE_ARRAY)
                    .with_logical_type(Some(LogicalType::String)),
            };
            fields.push(Arc::new(b.with_repetition(Repetition::OPTIONAL).build()?));
        }
        let schema = Arc::new(
            Type::group_type_builder("cases")
                .with_fields(fields)
                .build()?,
        );
        let props = Arc::new(WriterProperties::builder().build());
        let mut w = SerializedFileWriter::new(out, schema, props)?;
        let mut group = w.next_row_group()?;
        let mut j = 0;
        while let Some(mut col) = group.next_column()? {
            let cells = self.rows.iter().map(|r| &r[j]);
            let def: Vec<i16> = cells.clone().map(|c| i16::from(*c != Cell::Null)).collect();
            match self.kinds[j] {
                Kind::Int => {
                    let v: Vec<i64> = cells
                        .filter_map(|c| match c {
                            Cell::Int(i) => Some(*i),
                            _ => None,
                        })
                        .collect();
                    col.typed::<Int64Type>().write_batch(&v, Some(&def), None)?;
                }
                Kind::Float => {
                    let v: Vec<f64> = cells
                        .filter_map(|c| match c {
                            Cell::Float(x) => Some(*x),
                            _ => None,
                        })
                        .collect();
                    col.typed::<DoubleType>()
                        .write_batch(&v, Some(&def), None)?;
                }
                Kind::Bool => {
                    let v: Vec<bool> = cells
                        .filter_map(|c| match c {
                            Cell::Bool(b) => Some(*b),
                            _ => None,
                        })
                        .collect();
                    col.typed::<BoolType>().write_batch(&v, Some(&def), None)?;
                }
                Kind::Text => {
                    let v: Vec<ByteArray> = cells
                        .filter_map(|c| match c {
                            Cell::Text(s) => Some(ByteArray::from(s.as_str())),
                            _ => None,
                        })
                        .collect();
                    col.typed::<ByteArrayType>()
                        .write_batch(&v, Some(&def), None)?;
                }
            }
            col.close()?;
            j += 1;
        }
        group.close()?;
        w.close()?;
        Ok(())
    }
}

fn known_kind(known: &[(&str, Kind)], name: &str) -> Option<Kind> {
    known.iter().find(|(n, _)| *n == name).map(|(_, k)| *k)
}

/// The kind a column of cells of these kinds takes.
fn infer(kinds: impl Iterator<Item = Kind>) -> Kind {
    let mut seen: Option<Kind> = None;
    for k in kinds {
        seen = Some(match (seen, k) {
            (None, k) => k,
            (Some(a), b) if a == b => a,
            (Some(Kind::Int), Kind::Float) | (Some(Kind::Float), Kind::Int) => Kind::Float,
            _ => Kind::Text,
        });
    }
    seen.unwrap_or(Kind::Text)
}

/// The kind of a column of CSV texts (non-empty ones): what [`Cell::csv_text`] wrote.
fn infer_text<'a>(texts: impl Iterator<Item = &'a str>) -> Kind {
    infer(texts.map(|s| {
        if s.parse::<i64>().is_ok() {
            Kind::Int
        } else if s == "true" || s == "false" {
            Kind::Bool
        } else if s.parse::<f64>().is_ok() {
            Kind::Float
        } else {
            Kind::Text
        }
    }))
}

fn parse_cell(s: &str, kind: Kind) -> Result<Cell, String> {
    if s.is_empty() {
        return Ok(Cell::Null);
    }
    Ok(match kind {
        Kind::Int => Cell::Int(
            s.parse()
                .map_err(|e| format!("{s:?} is not an integer: {e}"))?,
        ),
        Kind::Float => Cell::float(Some(
            s.parse()
                .map_err(|e| format!("{s:?} is not a number: {e}"))?,
        )),
        Kind::Bool => match s {
            "true" => Cell::Bool(true),
            "false" => Cell::Bool(false),
            _ => return Err(format!("{s:?} is not true or false")),
        },
        Kind::Text => Cell::Text(s.to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn sample() -> Table {
        let mut rows = Vec::new();
        for (i, id) in ["0123456789", "abc,\"def\""].iter().enumerate() {
            let mut r = vec![
                ("case_id".to_string(), Cell::Text(id.to_string())),
                ("ord".into(), Cell::Int(i as i64)),
                ("refined".into(), Cell::Bool(i == 1)),
                ("mass_flow_g_s".into(), Cell::float(Some(229.0 + i as f64))),
                ("tiny".into(), Cell::float(Some(1e-7))),
                ("se".into(), Cell::float(Some(f64::NAN))),
            ];
            flatten_json(
                "",
                &json!({"mu_g": 0.1 * (i + 1) as f64, "seed": 7,
                        "measure_targets": {"field_rel_se": 0.008}, "preset": "quick"}),
                &mut r,
            );
            if i == 1 {
                r.push(("error".into(), Cell::Text("line 1\nline 2".into())));
            }
            rows.push(r);
        }
        Table::from_rows(rows, &[("case_id", Kind::Text), ("error", Kind::Text)]).expect("table")
    }

    #[test]
    fn kinds_and_nulls_follow_the_cells() {
        let t = sample();
        let kind = |n: &str| t.kinds()[t.columns().iter().position(|c| c == n).expect(n)];
        assert_eq!(kind("ord"), Kind::Int);
        assert_eq!(kind("refined"), Kind::Bool);
        assert_eq!(kind("mass_flow_g_s"), Kind::Float);
        assert_eq!(kind("seed"), Kind::Int);
        assert_eq!(kind("preset"), Kind::Text);
        assert_eq!(kind("measure_targets.field_rel_se"), Kind::Float);
        // A NaN is a null, as in the JSON API; a column never seen in a row is null there.
        assert!(t.column("se").expect("se").all(|c| *c == Cell::Null));
        let err: Vec<_> = t.column("error").expect("error").collect();
        assert_eq!(err[0], &Cell::Null);
    }

    #[test]
    fn csv_reads_back_as_the_same_table() {
        let t = sample();
        let csv = t.to_csv().expect("csv");
        assert!(
            csv.starts_with("case_id,ord,refined,mass_flow_g_s,tiny,se,"),
            "{csv}"
        );
        // 229.0 keeps its decimal point; 1e-7 its exponent.
        assert!(csv.contains(",229.0,1e-7,,"), "{csv}");
        let back =
            Table::read_csv(&csv, &[("case_id", Kind::Text), ("error", Kind::Text)]).expect("back");
        assert_eq!(back, t);
        // Without the declaration an all-digit id would read as a number: the reason
        // callers name their text columns.
        let guessed = Table::read_csv("case_id,x\n0123,1.5\n", &[]).expect("guessed");
        assert_eq!(guessed.kinds(), &[Kind::Int, Kind::Float]);
    }

    #[test]
    fn mixed_numbers_make_a_float_column_and_bad_cells_name_their_line() {
        let t = Table::from_rows(
            vec![
                vec![("x".into(), Cell::Int(2))],
                vec![("x".into(), Cell::Float(2.5))],
            ],
            &[],
        )
        .expect("table");
        assert_eq!(t.kinds(), &[Kind::Float]);
        assert_eq!(t.rows()[0][0], Cell::Float(2.0));
        let err = Table::read_csv("ord,x\n1,2.0\nlater,3.0\n", &[("ord", Kind::Int)])
            .expect_err("not an integer");
        assert!(err.to_string().contains("line 3") && err.to_string().contains("ord"));
        let err = Table::from_rows(
            vec![vec![("n".into(), Cell::Float(1.5))]],
            &[("n", Kind::Int)],
        )
        .expect_err("a float in an int column");
        assert!(err.to_string().contains("column n"), "{err}");
    }

    #[cfg(feature = "parquet")]
    #[test]
    fn parquet_holds_the_cells() {
        use parquet::file::reader::{FileReader, SerializedFileReader};
        use parquet::record::Field;
        let t = sample();
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cases.parquet");
        t.write_parquet(std::fs::File::create(&path).expect("create"))
            .expect("parquet");
        let r =
            SerializedFileReader::new(std::fs::File::open(&path).expect("open")).expect("reader");
        assert_eq!(r.metadata().file_metadata().num_rows(), 2);
        let rows: Vec<_> = r
            .get_row_iter(None)
            .expect("rows")
            .map(|x| x.expect("row"))
            .collect();
        let get = |i: usize, name: &str| {
            rows[i]
                .get_column_iter()
                .find(|(n, _)| n.as_str() == name)
                .map(|(_, f)| f.clone())
                .expect(name)
        };
        assert_eq!(get(0, "case_id"), Field::Str("0123456789".into()));
        assert_eq!(get(1, "ord"), Field::Long(1));
        assert_eq!(get(1, "refined"), Field::Bool(true));
        assert_eq!(get(1, "mass_flow_g_s"), Field::Double(230.0));
        assert_eq!(get(0, "se"), Field::Null);
        assert_eq!(get(0, "error"), Field::Null);
        assert_eq!(get(1, "error"), Field::Str("line 1\nline 2".into()));
    }
}
