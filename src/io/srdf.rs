//! The `<disable_collisions>` pairs of an SRDF (MoveIt's semantic robot description), with
//! roxmltree: which pairs of links are never checked for self-collision.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Why an SRDF could not be read. Every variant names the file.
#[derive(Debug, Error)]
pub enum SrdfError {
    /// The file could not be read.
    #[error("cannot read SRDF `{}`: {source}", path.display())]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not well-formed XML.
    #[error("malformed SRDF `{}`: {message}", path.display())]
    Parse {
        /// File.
        path: PathBuf,
        /// What the parser said (with the line and column).
        message: String,
    },
    /// The root element is not `<robot>`.
    #[error("`{}` is not an SRDF: its root element is <{root}>, not <robot>", path.display())]
    NotSrdf {
        /// File.
        path: PathBuf,
        /// The root element found.
        root: String,
    },
    /// A `<disable_collisions>` without `link1` or `link2`.
    #[error("`{}` line {line}: <disable_collisions> needs the attribute `{attribute}`", path.display())]
    MissingLink {
        /// File.
        path: PathBuf,
        /// Line of the element.
        line: u32,
        /// `link1` or `link2`.
        attribute: &'static str,
    },
}

/// The pairs of links an SRDF disables, in file order.
pub fn disabled_pairs(path: impl AsRef<Path>) -> Result<Vec<[String; 2]>, SrdfError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| SrdfError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// As [`disabled_pairs`], from the text of the file at `path`.
pub fn parse(text: &str, path: &Path) -> Result<Vec<[String; 2]>, SrdfError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| SrdfError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(SrdfError::NotSrdf {
            path: path.to_path_buf(),
            root: root.tag_name().name().to_string(),
        });
    }
    let mut out = Vec::new();
    for e in root.children().filter(|n| n.has_tag_name("disable_collisions")) {
        let attr = |attribute: &'static str| {
            e.attribute(attribute).ok_or_else(|| SrdfError::MissingLink {
                path: path.to_path_buf(),
                line: doc.text_pos_at(e.range().start).row,
                attribute,
            })
        };
        out.push([attr("link1")?.to_string(), attr("link2")?.to_string()]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_and_errors() {
        let p = Path::new("x.srdf");
        let ok = r#"<robot name="r"><group name="g"/><disable_collisions link1="a" link2="b" reason="Adjacent"/></robot>"#;
        assert_eq!(parse(ok, p).unwrap(), vec![["a".to_string(), "b".to_string()]]);
        let missing = "<robot name=\"r\">\n<disable_collisions link1=\"a\"/></robot>";
        let e = parse(missing, p).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("link2"), "{e}");
        let sdf = r#"<sdf version="1.6"><model name="m"/></sdf>"#;
        assert!(parse(sdf, p).unwrap_err().to_string().contains("not an SRDF"));
        assert!(parse("<robot", p).unwrap_err().to_string().contains("malformed"));
    }
}
