//! A singularity map as CSV (the csv crate): one row per cell, the two joint values (rad or
//! m), det(K N_sa) and σ_min; for the P6R with the plane chain at the elbow, the four factors
//! of Eq. 31 and the families that vanish at the cell.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::davies::p6r::{self, Dims, Family};
use crate::sweep::Map;

/// |factor| below which a cell is said to lie on a family.
pub const FAMILY_TOLERANCE: f64 = 1e-9;

/// Why the CSV cannot be written.
#[derive(Debug, Error)]
#[error("cannot write {path}: {message}")]
pub struct CsvError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

fn family_name(f: Family) -> &'static str {
    match f {
        Family::ElbowAligned => "elbow_aligned",
        Family::WristAligned => "wrist_aligned",
        Family::WristCentreOnAxis2 => "wrist_centre_on_axis2",
        Family::CollisionDirectionUnreachable => "collision_direction_unreachable",
    }
}

/// Writes `map` to `path` with the header `A,B,det,sigma_min` (the joints' names), then
/// `s3,s6,f3,u_dot_y4,family` when `p6r` gives the closed form.
pub fn write(map: &Map, names: [&str; 2], p6r: Option<&Dims>, path: &Path) -> Result<(), CsvError> {
    let fail = |e: &dyn std::fmt::Display| CsvError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(|e| fail(&e))?;
    let mut header = vec![names[0], names[1], "det", "sigma_min"];
    if p6r.is_some() {
        header.extend(["s3", "s6", "f3", "u_dot_y4", "family"]);
    }
    w.write_record(&header).map_err(|e| fail(&e))?;
    let [ax, bx] = map.spec.axes;
    let (tx, ty) = map.spec.plane_angles;
    let mut q: [f64; 7] = std::array::from_fn(|i| map.spec.q.get(i).copied().unwrap_or(0.0));
    let mut record: Vec<String> = Vec::with_capacity(9);
    for i in 0..ax.points {
        for j in 0..bx.points {
            let (a, b) = (ax.value(i), bx.value(j));
            let c = i * bx.points + j;
            record.clear();
            record.extend([a, b, map.det[c], map.sigma_min[c]].map(|v| v.to_string()));
            if let Some(dims) = p6r {
                q[ax.joint] = a;
                q[bx.joint] = b;
                let f = p6r::factors(dims, &q, tx, ty);
                record.extend([f.s3, f.s6, f.f3, f.u_dot_y4].map(|v| v.to_string()));
                let fams: Vec<&str> = p6r::families(&f, FAMILY_TOLERANCE)
                    .iter()
                    .map(family_name)
                    .collect();
                record.push(fams.join("+"));
            }
            w.write_record(&record).map_err(|e| fail(&e))?;
        }
    }
    w.flush().map_err(|e| fail(&e))
}
