//! The ways out of hopper-calib to the tools DEM people live in (issue 20): a job's cases as
//! one typed table that pandas reads as CSV ([`Table::to_csv`]) and, with the `parquet`
//! feature, as Parquet ([`Table::write_parquet`]).
//!
//! Why a typed table and not just CSV text: the CLI writes Parquet both from a database file
//! and from an API that only serves CSV, and the two must give the same file. So the CSV is
//! written so that its text says each cell's type (an integer has no decimal point, a float
//! always has one or an exponent — Rust's shortest round-trip `{:?}` form — a boolean is
//! `true`/`false`), [`Table::read_csv`] infers the same types back, and a table read from its
//! own CSV equals the table (tested). Columns whose text could look like another type (ids,
//! messages) are declared by the caller.
//!
//! With the `vtk` feature, [`snapshot`] writes a run's particle snapshots for ParaView (VTK
//! XML through `vtkio`) and OVITO (LAMMPS text dumps). [`lammps`] writes a case as a LAMMPS
//! deck that reproduces it.

pub mod cases;
pub mod lammps;
#[cfg(feature = "vtk")]
pub mod snapshot;

pub use cases::{flatten_json, Cell, Kind, Table, TableError, JOB_CASE_COLUMNS};
