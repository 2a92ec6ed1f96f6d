//! Particle snapshots for OVITO and ParaView (issue 20): a run's frames
//! ([`hopper::snapshot::Frame`]) as a VTK XML unstructured-grid time series with its `.pvd`
//! index (written through `vtkio`, one `.vtu` per frame, every bead a vertex cell), the
//! hopper's walls as one VTK poly-data surface (`walls.vtp`), and the same frames as one
//! LAMMPS text dump (`beads.lammpstrj`, the format `dump custom` writes and OVITO reads).
//! SI units, as LAMMPS's `units si`; the array names say them.
//!
//! The `.pvd` collection (which file holds which time) is not a format `vtkio` has: it is
//! written with `quick-xml`'s writer.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use hopper::snapshot::Frame;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataSet, IOBuffer, PolyDataPiece,
    UnstructuredGridPiece, Version, VertexNumbers, Vtk,
};

#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Vtk { path: String, reason: String },
    /// A dump that does not read as the writer writes it; `line` counts from 1.
    #[error("{path} line {line}: {reason}")]
    Dump {
        path: String,
        line: usize,
        reason: String,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SnapshotError + '_ {
    move |source| SnapshotError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// The columns of the dump's `ITEM: ATOMS` line, in order. `type` is 1 for a mobile bead, 2
/// for a fixed one; `front` is 1 in the glass-wall layer the camera sees.
pub const DUMP_COLUMNS: &str = "id type x y z vx vy vz omegax omegay omegaz radius contacts front";

/// Writes a run's snapshots into a directory as they come: `beads_NNNNN.vtu` per frame,
/// `beads.lammpstrj` (all frames), `walls.vtp` (once) and, on [`SeriesWriter::finish`],
/// `beads.pvd`.
pub struct SeriesWriter {
    dir: PathBuf,
    dump: BufWriter<File>,
    dump_path: PathBuf,
    bounds: ([f64; 3], [f64; 3]),
    periodic_z: bool,
    frames: Vec<(f64, String)>,
}

impl SeriesWriter {
    /// Creates `dir` (if missing) and writes the walls of `case` into it.
    pub fn create(dir: &Path, case: &hopper::Case) -> Result<Self, SnapshotError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        write_walls(&dir.join("walls.vtp"), &hopper::snapshot::wall_quads(case))?;
        let dump_path = dir.join("beads.lammpstrj");
        let dump = BufWriter::new(File::create(&dump_path).map_err(io_err(&dump_path))?);
        Ok(SeriesWriter {
            dir: dir.to_path_buf(),
            dump,
            dump_path,
            bounds: hopper::snapshot::bounds(case),
            periodic_z: !case.geometry().front_back_walls,
            frames: Vec::new(),
        })
    }

    /// Writes one frame: its `.vtu` and its block of the dump.
    pub fn write(&mut self, frame: &Frame) -> Result<(), SnapshotError> {
        let name = format!("beads_{:05}.vtu", self.frames.len());
        write_vtu(&self.dir.join(&name), frame)?;
        write_dump_frame(&mut self.dump, frame, self.bounds, self.periodic_z)
            .map_err(io_err(&self.dump_path))?;
        self.frames.push((frame.time_s, name));
        Ok(())
    }

    /// Flushes the dump and writes the `.pvd` index; returns the frames written.
    pub fn finish(mut self) -> Result<usize, SnapshotError> {
        self.dump.flush().map_err(io_err(&self.dump_path))?;
        write_pvd(&self.dir.join("beads.pvd"), &self.frames)?;
        Ok(self.frames.len())
    }
}

fn flat(v: &[[f64; 3]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

fn vtk_of(data: DataSet) -> Vtk {
    Vtk {
        version: Version::new((1, 0)),
        title: String::new(),
        byte_order: ByteOrder::LittleEndian,
        data,
        file_path: None,
    }
}

/// One frame as a `.vtu`: every bead a vertex cell at its centre, with its id, velocity,
/// angular velocity, radius, contact count, front-layer and fixed flags as point data.
pub fn write_vtu(path: &Path, f: &Frame) -> Result<(), SnapshotError> {
    let n = f.len() as u64;
    let flag = |v: &[bool]| v.iter().map(|&b| u8::from(b)).collect::<Vec<u8>>();
    let piece = UnstructuredGridPiece {
        points: IOBuffer::F64(flat(&f.pos_m)),
        cells: Cells {
            cell_verts: VertexNumbers::XML {
                connectivity: (0..n).collect(),
                offsets: (1..=n).collect(),
            },
            types: vec![CellType::Vertex; f.len()],
        },
        data: Attributes {
            point: vec![
                Attribute::scalars("id", 1).with_data(f.id.clone()),
                Attribute::vectors("velocity_m_s").with_data(flat(&f.vel_m_s)),
                Attribute::vectors("omega_rad_s").with_data(flat(&f.omega_rad_s)),
                Attribute::scalars("radius_m", 1).with_data(f.radius_m.clone()),
                Attribute::scalars("contacts", 1).with_data(f.contacts.clone()),
                Attribute::scalars("front_layer", 1).with_data(flag(&f.front_layer)),
                Attribute::scalars("fixed", 1).with_data(flag(&f.fixed)),
            ],
            cell: vec![],
        },
    };
    vtk_of(DataSet::inline(piece))
        .export(path)
        .map_err(|e| SnapshotError::Vtk {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
}

/// The walls as one poly-data surface of quadrilaterals.
pub fn write_walls(path: &Path, quads: &[[[f64; 3]; 4]]) -> Result<(), SnapshotError> {
    let points: Vec<f64> = quads.iter().flatten().flatten().copied().collect();
    let k = quads.len() as u64;
    let piece = PolyDataPiece {
        points: IOBuffer::F64(points),
        polys: Some(VertexNumbers::XML {
            connectivity: (0..4 * k).collect(),
            offsets: (1..=k).map(|i| 4 * i).collect(),
        }),
        ..Default::default()
    };
    vtk_of(DataSet::inline(piece))
        .export(path)
        .map_err(|e| SnapshotError::Vtk {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
}

/// The `.pvd` collection: each frame's file with its simulated time.
fn write_pvd(path: &Path, frames: &[(f64, String)]) -> Result<(), SnapshotError> {
    use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
    let file = File::create(path).map_err(io_err(path))?;
    let mut w = quick_xml::Writer::new_with_indent(BufWriter::new(file), b' ', 2);
    let mut root = BytesStart::new("VTKFile");
    root.push_attribute(("type", "Collection"));
    root.push_attribute(("version", "0.1"));
    root.push_attribute(("byte_order", "LittleEndian"));
    let mut events = vec![
        Event::Decl(BytesDecl::new("1.0", None, None)),
        Event::Start(root),
        Event::Start(BytesStart::new("Collection")),
    ];
    for (t, file) in frames {
        let mut e = BytesStart::new("DataSet");
        e.push_attribute(("timestep", format!("{t:?}").as_str()));
        e.push_attribute(("group", ""));
        e.push_attribute(("part", "0"));
        e.push_attribute(("file", file.as_str()));
        events.push(Event::Empty(e));
    }
    events.push(Event::End(BytesEnd::new("Collection")));
    events.push(Event::End(BytesEnd::new("VTKFile")));
    for e in events {
        w.write_event(e).map_err(|e| SnapshotError::Vtk {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
    }
    w.into_inner().flush().map_err(io_err(path))
}

/// One frame of a LAMMPS text dump (`ITEM: TIMESTEP` … `ITEM: ATOMS` and a line per bead).
/// The box is fixed (`ff`) in x and y, periodic in z when the case has no glass walls.
pub fn write_dump_frame(
    w: &mut impl Write,
    f: &Frame,
    (lo, hi): ([f64; 3], [f64; 3]),
    periodic_z: bool,
) -> std::io::Result<()> {
    writeln!(w, "ITEM: TIMESTEP\n{}", f.step)?;
    writeln!(w, "ITEM: NUMBER OF ATOMS\n{}", f.len())?;
    let z = if periodic_z { "pp" } else { "ff" };
    writeln!(w, "ITEM: BOX BOUNDS ff ff {z}")?;
    for k in 0..3 {
        writeln!(w, "{:?} {:?}", lo[k], hi[k])?;
    }
    writeln!(w, "ITEM: ATOMS {DUMP_COLUMNS}")?;
    for i in 0..f.len() {
        let (p, v, o) = (f.pos_m[i], f.vel_m_s[i], f.omega_rad_s[i]);
        writeln!(
            w,
            "{} {} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {} {}",
            f.id[i],
            if f.fixed[i] { 2 } else { 1 },
            p[0],
            p[1],
            p[2],
            v[0],
            v[1],
            v[2],
            o[0],
            o[1],
            o[2],
            f.radius_m[i],
            f.contacts[i],
            u8::from(f.front_layer[i]),
        )?;
    }
    Ok(())
}

/// One frame read back from a dump: the step and, per bead, the columns of
/// [`DUMP_COLUMNS`] as numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct DumpFrame {
    pub step: u64,
    pub rows: Vec<[f64; 14]>,
}

/// Reads every frame of a dump written by [`write_dump_frame`] (for tests, and for anyone
/// reading a series back without OVITO). An error names the line.
pub fn read_dump(path: &Path) -> Result<Vec<DumpFrame>, SnapshotError> {
    let file = File::open(path).map_err(io_err(path))?;
    let lines: Vec<String> = BufReader::new(file)
        .lines()
        .collect::<Result<_, _>>()
        .map_err(io_err(path))?;
    let bad = |line: usize, reason: String| SnapshotError::Dump {
        path: path.display().to_string(),
        line: line + 1,
        reason,
    };
    let mut frames = Vec::new();
    let mut k = 0;
    let get = |k: usize| lines.get(k).map(String::as_str);
    while k < lines.len() {
        if get(k) != Some("ITEM: TIMESTEP") {
            return Err(bad(k, "expected ITEM: TIMESTEP".into()));
        }
        let step = get(k + 1)
            .and_then(|s| s.trim().parse().ok())
            .ok_or_else(|| bad(k + 1, "not a step number".into()))?;
        let n: usize = get(k + 3)
            .and_then(|s| s.trim().parse().ok())
            .ok_or_else(|| bad(k + 3, "not an atom count".into()))?;
        let header = get(k + 8).unwrap_or_default();
        if header != format!("ITEM: ATOMS {DUMP_COLUMNS}") {
            return Err(bad(k + 8, format!("unexpected columns {header:?}")));
        }
        let mut rows = Vec::with_capacity(n);
        for j in 0..n {
            let at = k + 9 + j;
            let line = get(at).ok_or_else(|| bad(at, "file ends inside a frame".into()))?;
            let mut row = [0.0; 14];
            let mut m = 0;
            for (c, tok) in line.split_whitespace().enumerate() {
                if c >= 14 {
                    return Err(bad(at, "more than 14 columns".into()));
                }
                row[c] = tok
                    .parse()
                    .map_err(|e| bad(at, format!("column {}: {tok:?}: {e}", c + 1)))?;
                m = c + 1;
            }
            if m != 14 {
                return Err(bad(at, format!("{m} columns, not 14")));
            }
            rows.push(row);
        }
        frames.push(DumpFrame { step, rows });
        k += 9 + n;
    }
    Ok(frames)
}
