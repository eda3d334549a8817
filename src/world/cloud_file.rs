//! Point-cloud files: PLY (ASCII, binary little- and big-endian; the `vertex` element's `x`,
//! `y`, `z`, other properties and elements ignored) read with ply-rs-bw, and plain text with
//! one point per line (`x y z`, further columns ignored, `#` comments and blank lines
//! skipped). Every failure names the file and the line or element.

use std::io::BufReader;
use std::path::Path;

use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{Property, PropertyAccess, PropertyAccessResult};

use super::shape::{GeometryError, extension};

/// The points of a PLY or text file (extension `.ply`; `.xyz`, `.txt`, `.pts` or `.asc`).
pub fn read_points(path: &Path) -> Result<Vec<[f64; 3]>, GeometryError> {
    let bad = |reason: String| GeometryError::BadCloudFile {
        path: path.to_path_buf(),
        reason,
    };
    let ext = extension(path);
    let points = match ext.as_str() {
        "ply" => read_ply(path).map_err(bad)?,
        "xyz" | "txt" | "pts" | "asc" => {
            let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
            read_text(&text).map_err(bad)?
        }
        _ => {
            return Err(bad(format!(
                "unsupported point-cloud format `{ext}` (PLY, or x y z text as .xyz, .txt, .pts, .asc)"
            )));
        }
    };
    if points.is_empty() {
        return Err(bad("the file holds no points".into()));
    }
    Ok(points)
}

/// Points of `x y z` text, one per line.
fn read_text(text: &str) -> Result<Vec<[f64; 3]>, String> {
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut p = [0.0; 3];
        let mut fields = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|f| !f.is_empty());
        for (axis, value) in ["x", "y", "z"].iter().zip(p.iter_mut()) {
            let field = fields
                .next()
                .ok_or_else(|| format!("line {}: expected `x y z`, found `{line}`", i + 1))?;
            *value = field
                .parse()
                .map_err(|_| format!("line {}: {axis} `{field}` is not a number", i + 1))?;
        }
        points.push(p);
    }
    Ok(points)
}

/// One PLY element as far as a cloud needs it: its `x`, `y`, `z`.
#[derive(Default)]
struct Vertex([Option<f64>; 3]);

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Vertex::default()
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let Some(axis) = ["x", "y", "z"].iter().position(|a| *a == name) else {
            return PropertyAccessResult::Ignored;
        };
        let value = match property {
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            _ => return PropertyAccessResult::UnsupportedType,
        };
        self.0[axis] = Some(value);
        PropertyAccessResult::Set
    }
}

/// The `vertex` element's points of a PLY file.
fn read_ply(path: &Path) -> Result<Vec<[f64; 3]>, String> {
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut reader = Reader::new(BufReader::new(file));
    let parser = Parser::<Vertex>::new();
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| format!("header: {}", one_line(&e.to_string())))?;
    let Some(vertex) = header.elements.get("vertex") else {
        return Err("no `vertex` element in the header".into());
    };
    for axis in ["x", "y", "z"] {
        if !vertex.properties.contains_key(axis) {
            return Err(format!("the `vertex` element has no `{axis}` property"));
        }
    }
    // Elements are stored in header order: read up to the vertices.
    for (name, element) in &header.elements {
        let read = parser
            .read_payload_for_element(&mut reader, element, &header)
            .map_err(|e| format!("element `{name}`: {}", one_line(&e.to_string())))?;
        if name == "vertex" {
            return read
                .iter()
                .enumerate()
                .map(|(i, v)| match v.0 {
                    [Some(x), Some(y), Some(z)] => Ok([x, y, z]),
                    _ => Err(format!("vertex {i}: missing x, y or z")),
                })
                .collect();
        }
    }
    Err("no `vertex` element in the file".into())
}

/// ply-rs-bw's message on one line (it indents its details on further lines).
fn one_line(message: &str) -> String {
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("assur-cloud-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn binary_ply(points: &[[f64; 3]], truncate: usize) -> Vec<u8> {
        let mut bytes = format!(
            "ply\nformat binary_little_endian 1.0\ncomment a depth camera\nelement vertex {}\n\
             property float x\nproperty float y\nproperty float z\nproperty uchar red\n\
             element face 0\nproperty list uchar int vertex_indices\nend_header\n",
            points.len()
        )
        .into_bytes();
        for p in points {
            for c in p {
                bytes.extend((*c as f32).to_le_bytes());
            }
            bytes.push(200);
        }
        bytes.truncate(bytes.len() - truncate);
        bytes
    }

    #[test]
    fn ply_ascii_binary_and_text_give_the_same_points() {
        let points = [[0.5, -0.25, 1.0], [0.125, 2.0, -3.5], [0.0, 0.0, 0.75]];
        let ascii = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n\
                     property double z\nproperty float intensity\nend_header\n\
                     0.5 -0.25 1.0 9\n0.125 2.0 -3.5 9\n0.0 0.0 0.75 9\n";
        let text = "# x y z intensity\n0.5 -0.25 1.0 7\n\n0.125, 2.0, -3.5\n0 0 0.75\n";
        for path in [
            write("a.ply", ascii.as_bytes()),
            write("b.ply", &binary_ply(&points, 0)),
            write("c.xyz", text.as_bytes()),
        ] {
            assert_eq!(read_points(&path).unwrap(), points, "{}", path.display());
        }
    }

    #[test]
    fn malformed_files_are_refused_naming_file_and_place() {
        let points = [[0.5, -0.25, 1.0], [0.125, 2.0, -3.5], [0.0, 0.0, 0.75]];
        let err = |name: &str, bytes: &[u8]| read_points(&write(name, bytes)).unwrap_err().to_string();
        let e = err("cut.ply", &binary_ply(&points, 5));
        assert!(
            e.contains("cut.ply") && e.contains("vertex") && e.contains("got 2"),
            "{e}"
        );
        let e = err("cut_ascii.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n");
        assert!(e.contains("cut_ascii.ply") && e.contains("got 2"), "{e}");
        let e = err(
            "noz.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
        );
        assert!(e.contains("no `z` property"), "{e}");
        let e = err("bad.xyz", b"0 0 0\n1 2 three\n");
        assert!(
            e.contains("bad.xyz") && e.contains("line 2") && e.contains("`three`"),
            "{e}"
        );
        let e = err("short.xyz", b"0 0 0\n\n1 2\n");
        assert!(e.contains("line 3"), "{e}");
        assert!(err("empty.xyz", b"# nothing\n").contains("no points"));
        assert!(err("cloud.pcd", b"").contains("unsupported point-cloud format `pcd`"));
        let missing = read_points(Path::new("/nonexistent/cloud.ply"))
            .unwrap_err()
            .to_string();
        assert!(missing.contains("/nonexistent/cloud.ply"), "{missing}");
    }
}
