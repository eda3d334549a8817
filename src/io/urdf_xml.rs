//! The checks urdfdom makes that urdf-rs does not, on the XML itself (roxmltree, no
//! recursion), before urdf-rs parses it: the file is a URDF (not SDF or MJCF), nesting is
//! bounded, every link and joint is named, joints have a type, revolute and prismatic joints
//! have a `<limit>` with an effort and a velocity, and every number of a `<limit>`, `<origin>`
//! and `<axis>` is a finite number. Each refusal names the element and its line.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// The deepest element nesting accepted (a URDF needs 4; urdf-rs recurses per level).
pub const MAX_DEPTH: usize = 64;

/// The largest URDF read (bytes): robot descriptions are kilobytes (meshes are separate
/// files); parsing one of tens of megabytes takes urdf-rs many seconds.
pub const MAX_BYTES: usize = 8 << 20;

/// The most links (and the most joints) a URDF may have.
pub const MAX_LINKS: usize = 10_000;

/// What the XML check refused. `file` is empty for a URDF given as a string.
#[derive(Debug, Error, PartialEq)]
pub enum XmlError {
    /// Not well-formed XML.
    #[error("{file}: malformed XML: {message}")]
    Malformed {
        /// File.
        file: String,
        /// roxmltree's message, with the line and column.
        message: String,
    },
    /// Another robot format.
    #[error("{file}: this is {format}, not a URDF (root element <{root}>){hint}")]
    OtherFormat {
        /// File.
        file: String,
        /// The format recognised.
        format: &'static str,
        /// The root element.
        root: String,
        /// How to convert it, when known.
        hint: &'static str,
    },
    /// Nested too deep.
    #[error(
        "{file} line {line}: elements nested {depth} deep (a URDF needs 4; at most {MAX_DEPTH} are read)"
    )]
    TooDeep {
        /// File.
        file: String,
        /// Line of the first element too deep.
        line: u32,
        /// Its depth.
        depth: usize,
    },
    /// A file larger than [`MAX_BYTES`].
    #[error(
        "{file}: {bytes} bytes; a URDF of at most {MAX_BYTES} bytes is read (meshes belong in their own files)"
    )]
    TooLarge {
        /// File.
        file: String,
        /// Its size.
        bytes: usize,
    },
    /// More links or joints than [`MAX_LINKS`].
    #[error("{file} line {line}: <robot> has {count} {what}; at most {MAX_LINKS} are read")]
    TooMany {
        /// File.
        file: String,
        /// Line of the `<robot>` element.
        line: u32,
        /// `links` or `joints`.
        what: &'static str,
        /// How many.
        count: usize,
    },
    /// An attribute (or a child element, written `<parent>`) that must be there is not.
    #[error("{file} line {line}: <{element}>{name} has no {attribute}")]
    Missing {
        /// File.
        file: String,
        /// Line.
        line: u32,
        /// Element.
        element: String,
        /// ` of joint `…``, when known.
        name: String,
        /// What is missing: "`name` attribute", "<parent> element", …
        attribute: &'static str,
    },
    /// A revolute or prismatic joint without `<limit>` (urdfdom refuses it).
    #[error(
        "{file} line {line}: {kind} joint `{joint}` has no <limit> (revolute and prismatic joints need one, with effort and velocity)"
    )]
    NoLimit {
        /// File.
        file: String,
        /// Line of the joint.
        line: u32,
        /// Joint name.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A number that is not one.
    #[error("{file} line {line}: <{element}>{name} {attribute}=\"{value}\" is not {what}")]
    BadNumber {
        /// File.
        file: String,
        /// Line.
        line: u32,
        /// Element.
        element: String,
        /// ` of joint `…``, when known.
        name: String,
        /// Attribute.
        attribute: String,
        /// The text found.
        value: String,
        /// What it must be.
        what: &'static str,
    },
}

/// Checks the URDF text (see the module docs); `path` only names the file in messages.
pub fn check(text: &str, path: Option<&Path>) -> Result<(), Box<XmlError>> {
    check_xml(text, path).map_err(Box::new)
}

#[allow(clippy::result_large_err)]
fn check_xml(text: &str, path: Option<&Path>) -> Result<(), XmlError> {
    let file = path
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| PathBuf::from("<string>").display().to_string());
    if text.len() > MAX_BYTES {
        return Err(XmlError::TooLarge {
            file,
            bytes: text.len(),
        });
    }
    // Depth first, by a scan of the tags: the XML parsers recurse per level, and 15,000
    // nested elements overflow their stack.
    if let Some((line, depth)) = too_deep(text) {
        return Err(XmlError::TooDeep { file, line, depth });
    }
    let doc = roxmltree::Document::parse(text).map_err(|e| XmlError::Malformed {
        file: file.clone(),
        message: e.to_string(),
    })?;
    let line = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
    let root = doc.root_element();
    let root_name = root.tag_name().name();
    let other = match root_name {
        "robot" => None,
        "sdf" => Some(("an SDF file", ": convert it with `gz sdf -p` or export a URDF")),
        "mujoco" => Some(("an MJCF (MuJoCo) file", "")),
        _ => Some(("not a robot description", "")),
    };
    if let Some((format, hint)) = other {
        return Err(XmlError::OtherFormat {
            file,
            format,
            root: root_name.to_string(),
            hint,
        });
    }
    for what in ["links", "joints"] {
        let count = root
            .children()
            .filter(|n| n.has_tag_name(&what[..what.len() - 1]))
            .count();
        if count > MAX_LINKS {
            return Err(XmlError::TooMany {
                file,
                line: line(root),
                what,
                count,
            });
        }
    }
    let named = |n: roxmltree::Node| {
        n.attribute("name")
            .map(|v| format!(" of joint `{v}`"))
            .unwrap_or_default()
    };
    let missing = |n: roxmltree::Node, name: String, attribute| XmlError::Missing {
        file: file.clone(),
        line: line(n),
        element: n.tag_name().name().to_string(),
        name,
        attribute,
    };
    for n in root.children().filter(|n| n.is_element()) {
        match n.tag_name().name() {
            "link" => {
                let lname = n
                    .attribute("name")
                    .ok_or_else(|| missing(n, String::new(), "`name` attribute"))?;
                let of = format!(" of link `{lname}`");
                for o in n.descendants().filter(|o| o.has_tag_name("origin")) {
                    for a in ["xyz", "rpy"] {
                        if let Some(v) = o.attribute(a) {
                            numbers(v, a, o, &of, &file, &line)?;
                        }
                    }
                }
                let geometries = n
                    .descendants()
                    .filter(|g| g.is_element() && g.parent().is_some_and(|p| p.has_tag_name("geometry")));
                for g in geometries {
                    let (required, vectors): (&[&str], &[&str]) = match g.tag_name().name() {
                        "box" => (&["size"], &["size"]),
                        "sphere" => (&["radius"], &[]),
                        "cylinder" | "capsule" => (&["radius", "length"], &[]),
                        "mesh" => (&["filename"], &["scale"]),
                        _ => (&[], &[]),
                    };
                    for &a in required {
                        if g.attribute(a).is_none() {
                            return Err(missing(g, of.clone(), attribute_name(a)));
                        }
                    }
                    for a in ["size", "radius", "length", "scale"] {
                        if let Some(v) = g.attribute(a) {
                            let vector = vectors.contains(&a);
                            numbers(v, if vector { "xyz" } else { a }, g, &of, &file, &line).map_err(
                                |_| XmlError::BadNumber {
                                    file: file.clone(),
                                    line: line(g),
                                    element: g.tag_name().name().to_string(),
                                    name: of.clone(),
                                    attribute: a.to_string(),
                                    value: v.to_string(),
                                    what: if vector {
                                        "three finite numbers"
                                    } else {
                                        "a finite number"
                                    },
                                },
                            )?;
                        }
                    }
                }
            }
            "joint" => {
                let jname = n
                    .attribute("name")
                    .ok_or_else(|| missing(n, String::new(), "`name` attribute"))?;
                let tag = named(n);
                let kind = n
                    .attribute("type")
                    .ok_or_else(|| missing(n, tag.clone(), "`type` attribute"))?;
                for child in ["parent", "child"] {
                    let c = n.children().find(|c| c.has_tag_name(child)).ok_or_else(|| {
                        missing(
                            n,
                            tag.clone(),
                            if child == "parent" {
                                "<parent> element"
                            } else {
                                "<child> element"
                            },
                        )
                    })?;
                    c.attribute("link")
                        .ok_or_else(|| missing(c, tag.clone(), "`link` attribute"))?;
                }
                let limit = n.children().find(|c| c.has_tag_name("limit"));
                if matches!(kind, "revolute" | "prismatic") {
                    let l = limit.ok_or_else(|| XmlError::NoLimit {
                        file: file.clone(),
                        line: line(n),
                        joint: jname.to_string(),
                        kind: kind.to_string(),
                    })?;
                    for a in ["effort", "velocity"] {
                        l.attribute(a).ok_or_else(|| {
                            missing(
                                l,
                                tag.clone(),
                                if a == "effort" {
                                    "`effort` attribute"
                                } else {
                                    "`velocity` attribute"
                                },
                            )
                        })?;
                    }
                }
                for c in n.children().filter(|c| c.is_element()) {
                    let attrs: &[&str] = match c.tag_name().name() {
                        "limit" => &["lower", "upper", "effort", "velocity"],
                        "origin" => &["xyz", "rpy"],
                        "axis" => &["xyz"],
                        _ => &[],
                    };
                    for &a in attrs {
                        if let Some(v) = c.attribute(a) {
                            numbers(v, a, c, &tag, &file, &line)?;
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// The message name of a required geometry attribute.
fn attribute_name(a: &str) -> &'static str {
    match a {
        "size" => "`size` attribute",
        "radius" => "`radius` attribute",
        "length" => "`length` attribute",
        _ => "`filename` attribute",
    }
}

/// The line and depth of the first element nested deeper than [`MAX_DEPTH`], by a scan of
/// the tags (comments, processing instructions, CDATA and quoted attribute values skipped).
fn too_deep(text: &str) -> Option<(u32, usize)> {
    let b = text.as_bytes();
    let (mut i, mut depth, mut line) = (0, 0usize, 1u32);
    let skip_to = |from: usize, end: &[u8]| -> usize {
        b[from..]
            .windows(end.len())
            .position(|w| w == end)
            .map_or(b.len(), |p| from + p + end.len())
    };
    while i < b.len() {
        match b[i] {
            b'\n' => {
                line += 1;
                i += 1;
            }
            b'<' => {
                let next = b.get(i + 1).copied();
                let end = if b[i..].starts_with(b"<!--") {
                    skip_to(i, b"-->")
                } else if b[i..].starts_with(b"<![CDATA[") {
                    skip_to(i, b"]]>")
                } else if matches!(next, Some(b'?')) {
                    skip_to(i, b"?>")
                } else {
                    // A tag: to its '>' outside quotes.
                    let mut j = i + 1;
                    let mut quote = None;
                    while j < b.len() {
                        match (quote, b[j]) {
                            (None, b'"' | b'\'') => quote = Some(b[j]),
                            (Some(q), c) if c == q => quote = None,
                            (None, b'>') => break,
                            _ => {}
                        }
                        j += 1;
                    }
                    match next {
                        Some(b'/') => depth = depth.saturating_sub(1),
                        Some(b'!') => {}
                        _ if j > 0 && b.get(j - 1) == Some(&b'/') => {}
                        _ => {
                            depth += 1;
                            if depth > MAX_DEPTH {
                                return Some((line, depth));
                            }
                        }
                    }
                    j + 1
                };
                line += b[i..end.min(b.len())].iter().filter(|&&c| c == b'\n').count() as u32;
                i = end;
            }
            _ => i += 1,
        }
    }
    None
}

/// Every whitespace-separated number of `value` is a finite number (three for vectors).
#[allow(clippy::result_large_err)]
fn numbers(
    value: &str,
    attribute: &str,
    n: roxmltree::Node,
    name: &str,
    file: &str,
    line: &dyn Fn(roxmltree::Node) -> u32,
) -> Result<(), XmlError> {
    // The line only for a refusal: finding it scans the text from the start.
    let bad = |what| XmlError::BadNumber {
        file: file.to_string(),
        line: line(n),
        element: n.tag_name().name().to_string(),
        name: name.to_string(),
        attribute: attribute.to_string(),
        value: value.to_string(),
        what,
    };
    let vector = matches!(attribute, "xyz" | "rpy");
    let parts: Vec<&str> = value.split_whitespace().collect();
    if vector && parts.len() != 3 {
        return Err(bad("three numbers"));
    }
    if !vector && parts.len() != 1 {
        return Err(bad("one number"));
    }
    // An origin's position is a length: as large as the geometry sizes may be, at most (a
    // joint 1e308 m away overflows the poses and the distances to infinity and NaN).
    let length = n.has_tag_name("origin") && attribute == "xyz";
    for p in parts {
        match p.parse::<f64>() {
            Ok(x) if length && x.abs() > crate::io::urdf::MAX_SIZE => {
                return Err(bad("three lengths of at most 1e3 m"));
            }
            Ok(x) if x.is_finite() => {}
            Ok(_) => return Err(bad("a finite number")),
            Err(_) => return Err(bad("a number")),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        check(text, Some(Path::new("r.urdf"))).unwrap_err().to_string()
    }

    #[test]
    fn refusals_name_the_element_and_the_line() {
        let e = err(
            "<robot name=\"r\">\n<link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/></joint></robot>",
        );
        assert!(e.contains("line 3") && e.contains("`j` has no <limit>"), "{e}");
        let e = err(
            "<robot name=\"r\"><joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><limit effort=\"nan\" velocity=\"1\"/></joint></robot>",
        );
        assert!(e.contains("effort=\"nan\" is not a finite number"), "{e}");
        let e = err("<robot name=\"r\"><joint type=\"fixed\"/></robot>");
        assert!(e.contains("<joint> has no `name` attribute"), "{e}");
        let e = err("<robot name=\"r\"><joint name=\"j\" type=\"fixed\"><child link=\"b\"/></joint></robot>");
        assert!(e.contains("<joint> of joint `j` has no <parent> element"), "{e}");
        let e = err("<sdf version=\"1.7\"><model name=\"m\"/></sdf>");
        assert!(e.contains("an SDF file, not a URDF"), "{e}");
        let deep = format!(
            "<robot name=\"r\">{}{}</robot>",
            "<a>".repeat(15_000),
            "</a>".repeat(15_000)
        );
        assert!(err(&deep).contains("nested 65 deep"));
        let e = err(
            "<robot name=\"r\"><joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/><origin xyz=\"0 0\"/></joint></robot>",
        );
        assert!(e.contains("xyz=\"0 0\" is not three numbers"), "{e}");
    }
}
