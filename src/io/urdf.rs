//! Loading a [`Robot`] from URDF with urdf-rs.
//!
//! The whole tree is validated first (unique names, every referenced link exists, one root,
//! every link reached exactly once, finite numbers, non-zero axes, sane geometry), then the
//! chain from the base link to the tip link is extracted. Moving joints become zero-posture
//! screws in the base frame (seed Eq. 2, Table 1); fixed joints fold their links into the
//! body before them; branches off the chain that hang on fixed joints stay attached, branches
//! behind moving joints are left out (with a warning).

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

use nalgebra::{Unit, Vector3};
use thiserror::Error;

use crate::kinematics::{Geometry, Joint, JointKind, Limits, Link, LinkId, Robot, Shape};
use crate::spatial::screw::{self, Pose};

/// Where and how to load.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Base link of the chain (default: the root of the tree).
    pub base: Option<String>,
    /// Tip link of the chain (default: the single leaf below the base).
    pub tip: Option<String>,
    /// Extra folders to search for `package://NAME/…` (each holds package folders, or is one).
    pub package_paths: Vec<PathBuf>,
    /// Values for joints off the chain (a gripper's fingers): each is held there and its
    /// links move with its parent. Joints not named are held at 0, or at the limit nearest 0.
    pub held: BTreeMap<String, f64>,
}

/// Why a URDF could not be turned into a robot. Every variant names the offending element.
#[derive(Debug, Error)]
pub enum UrdfError {
    /// The file could not be read.
    #[error("cannot read URDF `{path}`: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The XML is malformed or not a URDF.
    #[error("malformed URDF{}: {message}", location(.path))]
    Parse {
        /// File, when loading from one.
        path: Option<PathBuf>,
        /// What the parser said.
        message: String,
    },
    /// A held value is outside the joint's limits.
    #[error("off-chain joint `{joint}` cannot be held at {value}: outside its limits [{lower}, {upper}]")]
    HeldOutsideLimits {
        /// Joint name.
        joint: String,
        /// The value asked for.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A held value names a joint that is not off the chain.
    #[error("`{0}` is not a moving joint off the chain, so it cannot be held (off-chain joints: {1})")]
    NotHeld(String, String),
    /// The XML check before parsing (urdfdom's rules, other formats, nesting).
    #[error(transparent)]
    Xml(Box<crate::io::urdf_xml::XmlError>),
    /// Two links share a name.
    #[error("link `{0}` is defined twice")]
    DuplicateLink(String),
    /// Two joints share a name.
    #[error("joint `{0}` is defined twice")]
    DuplicateJoint(String),
    /// A joint refers to a link that does not exist.
    #[error("joint `{joint}` names {role} link `{link}`, which is not defined")]
    UndefinedLink {
        /// Joint name.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// A link is the child of two joints.
    #[error("link `{link}` is reached twice: it is the child of joints `{first}` and `{second}`")]
    LinkReachedTwice {
        /// Link name.
        link: String,
        /// First joint.
        first: String,
        /// Second joint.
        second: String,
    },
    /// More than one link has no parent joint.
    #[error("the tree has {} roots ({}); a robot has exactly one", .0.len(), .0.join(", "))]
    MultipleRoots(Vec<String>),
    /// Links that cannot be reached from the root (they form a cycle).
    #[error("links not reachable from the root (a cycle of joints?): {}", .0.join(", "))]
    Unreachable(Vec<String>),
    /// The tree has no links, or every link has a parent (a cycle).
    #[error("the URDF has no root link")]
    NoRoot,
    /// `--base` names no link.
    #[error("unknown base link `{name}` (links: {})", few(.known))]
    UnknownBase {
        /// The name asked for.
        name: String,
        /// Links that exist.
        known: Vec<String>,
    },
    /// `--tip` names no link.
    #[error("unknown tip link `{name}` (links: {})", few(.known))]
    UnknownTip {
        /// The name asked for.
        name: String,
        /// Links that exist.
        known: Vec<String>,
    },
    /// No tip was given and the tree below the base has several leaves.
    #[error("the tip is ambiguous: leaves below `{base}` are {}; choose one with --tip", few(.leaves))]
    AmbiguousTip {
        /// Base link.
        base: String,
        /// Candidate leaves.
        leaves: Vec<String>,
    },
    /// The tip is not below the base.
    #[error("tip link `{tip}` is not below base link `{base}`")]
    TipNotBelowBase {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// A joint type assur cannot put in a chain.
    #[error("joint `{joint}` is {kind}; chains support revolute, continuous, prismatic and fixed joints")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// `floating`, `planar` or `spherical`.
        kind: &'static str,
    },
    /// A moving joint's axis has zero length.
    #[error("joint `{0}` has a zero-length axis")]
    ZeroAxis(String),
    /// A NaN or infinite number where a finite one is required.
    #[error("{element}: {field} is not finite ({value})")]
    NonFinite {
        /// `joint `j`` or `link `l``.
        element: String,
        /// Which attribute.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// Limits that cannot hold.
    #[error("joint `{joint}`: lower limit {lower} is above upper limit {upper}")]
    InvertedLimits {
        /// Joint name.
        joint: String,
        /// Lower.
        lower: f64,
        /// Upper.
        upper: f64,
    },
    /// A negative velocity limit.
    #[error("joint `{joint}`: velocity limit {value} is negative")]
    NegativeVelocity {
        /// Joint name.
        joint: String,
        /// The value.
        value: f64,
    },
    /// A `<mimic>` joint in the chain (its motion is not independent).
    #[error("joint `{joint}` mimics `{source_joint}`; mimic joints inside the chain are not supported")]
    MimicInChain {
        /// Joint name.
        joint: String,
        /// The joint it follows.
        source_joint: String,
    },
    /// A `<mimic>` element names a joint that does not exist.
    #[error("joint `{joint}` mimics `{source_joint}`, which is not defined")]
    UndefinedMimicSource {
        /// Joint name.
        joint: String,
        /// The missing joint.
        source_joint: String,
    },
    /// A geometry with a non-positive, non-finite or too large size (above [`MAX_SIZE`]).
    #[error(
        "link `{link}`: {what} has invalid size {value:e} (sizes are positive and at most 1e3 m; mesh scales non-zero and at most 1e3)"
    )]
    BadGeometry {
        /// Link name.
        link: String,
        /// The element.
        what: &'static str,
        /// The bad number.
        value: f64,
    },
}

/// The largest geometry size (m) and mesh scale accepted: larger ones break the distance
/// queries (parry panics on a box of 1e308 m).
pub const MAX_SIZE: f64 = 1e3;

fn location(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map(|p| format!(" `{}`", p.display()))
        .unwrap_or_default()
}

/// Loads the URDF file at `path`.
pub fn load(path: impl AsRef<Path>, options: &LoadOptions) -> Result<Robot, UrdfError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    crate::io::urdf_xml::check(&text, Some(path)).map_err(UrdfError::Xml)?;
    let parsed = urdf_rs::read_from_string(&text).map_err(|e| UrdfError::Parse {
        path: Some(path.to_path_buf()),
        message: e.to_string(),
    })?;
    build(&parsed, path.parent(), options)
}

/// The seed's P6R with the dimensions `dims` ([`crate::davies::p6r::urdf_text`]), loaded.
pub fn p6r(dims: &crate::davies::p6r::Dims) -> Result<Robot, UrdfError> {
    load_str(
        &crate::davies::p6r::urdf_text(dims),
        None,
        &LoadOptions::default(),
    )
}

/// The first ten names of a list, then how many more (an error stays one readable line).
fn few(names: &[String]) -> String {
    match names.len() {
        0..=10 => names.join(", "),
        n => format!("{}, … ({} more)", names[..10].join(", "), n - 10),
    }
}

/// Loads a URDF from a string; relative mesh paths resolve against `dir` when given.
pub fn load_str(text: &str, dir: Option<&Path>, options: &LoadOptions) -> Result<Robot, UrdfError> {
    crate::io::urdf_xml::check(text, None).map_err(UrdfError::Xml)?;
    let parsed = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse {
        path: None,
        message: e.to_string(),
    })?;
    build(&parsed, dir, options)
}

fn kind_name(t: &urdf_rs::JointType) -> &'static str {
    match t {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

fn finite(element: impl Fn() -> String, field: &'static str, values: &[f64]) -> Result<(), UrdfError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(UrdfError::NonFinite {
            element: element(),
            field,
            value,
        }),
        None => Ok(()),
    }
}

/// The validated tree: parent joint of every link, children of every link.
struct Tree<'a> {
    urdf: &'a urdf_rs::Robot,
    link_index: HashMap<&'a str, usize>,
    parent_joint: Vec<Option<usize>>,
    child_joints: Vec<Vec<usize>>,
}

impl<'a> Tree<'a> {
    fn new(urdf: &'a urdf_rs::Robot) -> Result<Self, UrdfError> {
        let mut link_index = HashMap::new();
        for (i, l) in urdf.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(UrdfError::DuplicateLink(l.name.clone()));
            }
        }
        let mut joint_names = HashSet::new();
        let mut parent_joint: Vec<Option<usize>> = vec![None; urdf.links.len()];
        let mut child_joints = vec![Vec::new(); urdf.links.len()];
        for (ji, j) in urdf.joints.iter().enumerate() {
            if !joint_names.insert(j.name.as_str()) {
                return Err(UrdfError::DuplicateJoint(j.name.clone()));
            }
            let find = |role, name: &str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| UrdfError::UndefinedLink {
                        joint: j.name.clone(),
                        role,
                        link: name.to_string(),
                    })
            };
            let p = find("parent", &j.parent.link)?;
            let c = find("child", &j.child.link)?;
            if let Some(first) = parent_joint[c] {
                return Err(UrdfError::LinkReachedTwice {
                    link: j.child.link.clone(),
                    first: urdf.joints[first].name.clone(),
                    second: j.name.clone(),
                });
            }
            parent_joint[c] = Some(ji);
            child_joints[p].push(ji);
        }
        let tree = Tree {
            urdf,
            link_index,
            parent_joint,
            child_joints,
        };
        tree.check_rooted()?;
        Ok(tree)
    }

    fn check_rooted(&self) -> Result<(), UrdfError> {
        let roots: Vec<usize> = (0..self.urdf.links.len())
            .filter(|&i| self.parent_joint[i].is_none())
            .collect();
        match roots.len() {
            0 => return Err(UrdfError::NoRoot),
            1 => {}
            _ => {
                return Err(UrdfError::MultipleRoots(
                    roots.iter().map(|&i| self.urdf.links[i].name.clone()).collect(),
                ));
            }
        }
        let mut seen = vec![false; self.urdf.links.len()];
        let mut stack = vec![roots[0]];
        while let Some(l) = stack.pop() {
            seen[l] = true;
            stack.extend(self.child_joints[l].iter().map(|&j| self.child_of(j)));
        }
        let unreachable: Vec<String> = (0..seen.len())
            .filter(|&i| !seen[i])
            .map(|i| self.urdf.links[i].name.clone())
            .collect();
        if unreachable.is_empty() {
            Ok(())
        } else {
            Err(UrdfError::Unreachable(unreachable))
        }
    }

    fn child_of(&self, joint: usize) -> usize {
        self.link_index[self.urdf.joints[joint].child.link.as_str()]
    }

    fn parent_of(&self, joint: usize) -> usize {
        self.link_index[self.urdf.joints[joint].parent.link.as_str()]
    }

    fn root(&self) -> usize {
        (0..self.urdf.links.len())
            .find(|&i| self.parent_joint[i].is_none())
            .unwrap_or(0)
    }

    fn known(&self) -> Vec<String> {
        self.urdf.links.iter().map(|l| l.name.clone()).collect()
    }

    /// Leaves in the subtree of `link`.
    fn leaves_below(&self, link: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut stack = vec![link];
        while let Some(l) = stack.pop() {
            if self.child_joints[l].is_empty() {
                out.push(l);
            }
            stack.extend(self.child_joints[l].iter().rev().map(|&j| self.child_of(j)));
        }
        out
    }

    /// Joints from `base` down to `tip`, in order, or `None` if `tip` is not below `base`.
    fn path(&self, base: usize, tip: usize) -> Option<Vec<usize>> {
        let mut joints = Vec::new();
        let mut at = tip;
        while at != base {
            let j = self.parent_joint[at]?;
            joints.push(j);
            at = self.parent_of(j);
        }
        joints.reverse();
        Some(joints)
    }
}

fn check_joint(j: &urdf_rs::Joint) -> Result<(), UrdfError> {
    let el = || format!("joint `{}`", j.name);
    finite(el, "origin xyz", &j.origin.xyz.0)?;
    finite(el, "origin rpy", &j.origin.rpy.0)?;
    let moving = matches!(
        j.joint_type,
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous | urdf_rs::JointType::Prismatic
    );
    if moving {
        finite(el, "axis xyz", &j.axis.xyz.0)?;
        if Vector3::from(j.axis.xyz.0).norm() < 1e-12 {
            return Err(UrdfError::ZeroAxis(j.name.clone()));
        }
    }
    if matches!(
        j.joint_type,
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic
    ) {
        let l = &j.limit;
        if l.lower.is_nan() || l.upper.is_nan() {
            return Err(UrdfError::NonFinite {
                element: el(),
                field: "limit",
                value: f64::NAN,
            });
        }
        if l.lower > l.upper {
            return Err(UrdfError::InvertedLimits {
                joint: j.name.clone(),
                lower: l.lower,
                upper: l.upper,
            });
        }
    }
    if j.limit.velocity.is_nan() {
        return Err(UrdfError::NonFinite {
            element: el(),
            field: "limit velocity",
            value: j.limit.velocity,
        });
    }
    if j.limit.velocity < 0.0 {
        return Err(UrdfError::NegativeVelocity {
            joint: j.name.clone(),
            value: j.limit.velocity,
        });
    }
    Ok(())
}

fn limits_of(j: &urdf_rs::Joint) -> Limits {
    let positive_or_inf = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
    let (lower, upper) = match j.joint_type {
        urdf_rs::JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        // URDF 1.0 writes "no limit" as lower = upper = 0 only for continuous joints; a
        // revolute or prismatic joint with equal bounds is locked, which we keep.
        _ => (j.limit.lower, j.limit.upper),
    };
    Limits {
        lower,
        upper,
        velocity: positive_or_inf(j.limit.velocity),
        effort: positive_or_inf(j.limit.effort),
    }
}

/// Resolves mesh URIs: `package://NAME/rest`, `file://…`, absolute and relative paths.
struct MeshResolver {
    dir: Option<PathBuf>,
    package_paths: Vec<PathBuf>,
}

impl MeshResolver {
    fn new(dir: Option<&Path>, extra: &[PathBuf]) -> Self {
        let mut package_paths = extra.to_vec();
        for var in ["ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"] {
            if let Some(v) = std::env::var_os(var) {
                for p in std::env::split_paths(&v) {
                    package_paths.push(p.join("share"));
                    package_paths.push(p);
                }
            }
        }
        MeshResolver {
            dir: dir.map(Path::to_path_buf),
            package_paths,
        }
    }

    fn resolve(&self, uri: &str) -> Option<PathBuf> {
        let existing = |p: PathBuf| p.is_file().then_some(p);
        if let Some(rest) = uri.strip_prefix("package://") {
            let (pkg, rel) = rest.split_once('/')?;
            // Folders above the URDF: one of them may be the package, or hold it.
            let ancestors = self.dir.iter().flat_map(|d| d.ancestors().map(Path::to_path_buf));
            for a in ancestors.chain(self.package_paths.iter().cloned()) {
                if a.file_name().is_some_and(|n| n == pkg)
                    && let Some(p) = existing(a.join(rel))
                {
                    return Some(p);
                }
                if let Some(p) = existing(a.join(pkg).join(rel)) {
                    return Some(p);
                }
            }
            return None;
        }
        let raw = uri.strip_prefix("file://").unwrap_or(uri);
        let p = Path::new(raw);
        if p.is_absolute() {
            return existing(p.to_path_buf());
        }
        existing(self.dir.as_deref().unwrap_or(Path::new(".")).join(p))
    }
}

fn convert_geometry(
    link: &str,
    g: &urdf_rs::Geometry,
    resolver: &MeshResolver,
    kind: &str,
    warnings: &mut Vec<String>,
) -> Result<Geometry, UrdfError> {
    let positive = |what: &'static str, v: f64| {
        if v.is_finite() && v > 0.0 && v <= MAX_SIZE {
            Ok(v)
        } else {
            Err(UrdfError::BadGeometry {
                link: link.to_string(),
                what,
                value: v,
            })
        }
    };
    Ok(match g {
        urdf_rs::Geometry::Box { size } => {
            for &s in &size.0 {
                positive("box size", s)?;
            }
            Geometry::Box {
                size: Vector3::from(size.0),
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => Geometry::Cylinder {
            radius: positive("cylinder radius", *radius)?,
            length: positive("cylinder length", *length)?,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Geometry::Capsule {
            radius: positive("capsule radius", *radius)?,
            length: positive("capsule length", *length)?,
        },
        urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere {
            radius: positive("sphere radius", *radius)?,
        },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
            for &s in &scale {
                if !s.is_finite() || s == 0.0 || s.abs() > MAX_SIZE {
                    return Err(UrdfError::BadGeometry {
                        link: link.to_string(),
                        what: "mesh scale",
                        value: s,
                    });
                }
            }
            let path = resolver.resolve(filename);
            if path.is_none() {
                warnings.push(format!(
                    "link `{link}`: {kind} mesh `{filename}` not found (searched the URDF's folder, its parents and the package paths)"
                ));
            }
            Geometry::Mesh {
                uri: filename.clone(),
                path,
                scale: Vector3::from(scale),
                mode: None,
            }
        }
    })
}

fn convert_shapes<'s>(
    link: &urdf_rs::Link,
    elements: impl Iterator<Item = (&'s Option<String>, &'s urdf_rs::Pose, &'s urdf_rs::Geometry)>,
    kind: &str,
    resolver: &MeshResolver,
    warnings: &mut Vec<String>,
) -> Result<Vec<Shape>, UrdfError> {
    elements
        .map(|(name, origin, geometry)| {
            let el = || format!("link `{}` {kind}", link.name);
            finite(el, "origin xyz", &origin.xyz.0)?;
            finite(el, "origin rpy", &origin.rpy.0)?;
            Ok(Shape {
                name: name.clone(),
                origin: screw::pose_from_xyz_rpy(origin.xyz.0, origin.rpy.0),
                geometry: convert_geometry(&link.name, geometry, resolver, kind, warnings)?,
            })
        })
        .collect()
}

fn build(urdf: &urdf_rs::Robot, dir: Option<&Path>, options: &LoadOptions) -> Result<Robot, UrdfError> {
    let tree = Tree::new(urdf)?;
    let joint_names: HashSet<&str> = urdf.joints.iter().map(|j| j.name.as_str()).collect();
    for j in &urdf.joints {
        check_joint(j)?;
        if let Some(m) = &j.mimic
            && !joint_names.contains(m.joint.as_str())
        {
            return Err(UrdfError::UndefinedMimicSource {
                joint: j.name.clone(),
                source_joint: m.joint.clone(),
            });
        }
    }
    let base = match &options.base {
        None => tree.root(),
        Some(name) => *tree
            .link_index
            .get(name.as_str())
            .ok_or_else(|| UrdfError::UnknownBase {
                name: name.clone(),
                known: tree.known(),
            })?,
    };
    let tip = match &options.tip {
        Some(name) => *tree
            .link_index
            .get(name.as_str())
            .ok_or_else(|| UrdfError::UnknownTip {
                name: name.clone(),
                known: tree.known(),
            })?,
        None => {
            let leaves = tree.leaves_below(base);
            if leaves.len() != 1 {
                return Err(UrdfError::AmbiguousTip {
                    base: urdf.links[base].name.clone(),
                    leaves: leaves.iter().map(|&l| urdf.links[l].name.clone()).collect(),
                });
            }
            leaves[0]
        }
    };
    let path = tree.path(base, tip).ok_or_else(|| UrdfError::TipNotBelowBase {
        base: urdf.links[base].name.clone(),
        tip: urdf.links[tip].name.clone(),
    })?;
    for &ji in &path {
        let j = &urdf.joints[ji];
        if let t @ (urdf_rs::JointType::Floating
        | urdf_rs::JointType::Planar
        | urdf_rs::JointType::Spherical) = &j.joint_type
        {
            return Err(UrdfError::UnsupportedJoint {
                joint: j.name.clone(),
                kind: kind_name(t),
            });
        }
        if let Some(m) = &j.mimic
            && j.joint_type != urdf_rs::JointType::Fixed
        {
            return Err(UrdfError::MimicInChain {
                joint: j.name.clone(),
                source_joint: m.joint.clone(),
            });
        }
    }
    let on_path: HashSet<usize> = path.iter().copied().collect();
    for name in options.held.keys() {
        let off_chain = |j: &&urdf_rs::Joint| {
            j.joint_type != urdf_rs::JointType::Fixed && !path.iter().any(|&p| urdf.joints[p].name == j.name)
        };
        if !urdf.joints.iter().filter(off_chain).any(|j| &j.name == name) {
            let names: Vec<&str> = urdf
                .joints
                .iter()
                .filter(off_chain)
                .map(|j| j.name.as_str())
                .collect();
            return Err(UrdfError::NotHeld(name.clone(), names.join(", ")));
        }
    }
    let resolver = MeshResolver::new(dir, &options.package_paths);
    let mut b = Builder {
        urdf,
        tree: &tree,
        resolver,
        on_path,
        held: &options.held,
        joints: Vec::new(),
        links: Vec::new(),
        warnings: Vec::new(),
        tip_id: None,
        tip,
    };
    b.walk(base)?;
    let tip_id = b.tip_id.unwrap_or(LinkId(0));
    Ok(Robot {
        name: urdf.name.clone(),
        joints: b.joints,
        links: b.links,
        base: LinkId(0),
        tip: tip_id,
        warnings: b.warnings,
    })
}

struct Builder<'a> {
    urdf: &'a urdf_rs::Robot,
    tree: &'a Tree<'a>,
    resolver: MeshResolver,
    on_path: HashSet<usize>,
    held: &'a BTreeMap<String, f64>,
    joints: Vec<Joint>,
    links: Vec<Link>,
    warnings: Vec<String>,
    tip_id: Option<LinkId>,
    tip: usize,
}

impl Builder<'_> {
    /// Adds every link below `root` in depth-first order (the order a recursive walk gives),
    /// with an explicit stack so a long chain of fixed links cannot overflow the call stack.
    /// Path joints become screws; fixed joints fold their child into the body before them;
    /// joints off the path are held at [`held_value`] and move their links with the parent.
    fn walk(&mut self, root: usize) -> Result<(), UrdfError> {
        // (link, zero-posture pose, moving joints before it, the path joint that reaches it)
        let mut stack: Vec<(usize, Pose, usize, Option<Joint>)> = vec![(root, Pose::identity(), 0, None)];
        while let Some((link, pose, mut body, joint)) = stack.pop() {
            let ul = &self.urdf.links[link];
            let id = LinkId(self.links.len());
            if let Some(mut j) = joint {
                j.child = id;
                self.joints.push(j);
                body = self.joints.len();
            }
            if link == self.tip {
                self.tip_id = Some(id);
            }
            let collisions = convert_shapes(
                ul,
                ul.collision.iter().map(|c| (&c.name, &c.origin, &c.geometry)),
                "collision",
                &self.resolver,
                &mut self.warnings,
            )?;
            let visuals = convert_shapes(
                ul,
                ul.visual.iter().map(|v| (&v.name, &v.origin, &v.geometry)),
                "visual",
                &self.resolver,
                &mut self.warnings,
            )?;
            self.links.push(Link {
                name: ul.name.clone(),
                body,
                zero_pose: pose,
                collisions,
                visuals,
            });
            let mut children = Vec::new();
            for &ji in &self.tree.child_joints[link] {
                let j = &self.urdf.joints[ji];
                let child = self.tree.child_of(ji);
                let frame = pose * screw::pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
                // Scaled before normalising, so that an axis of 1e308 does not overflow.
                let raw = Vector3::from(j.axis.xyz.0);
                let local = Unit::new_normalize(raw / raw.amax());
                match j.joint_type {
                    urdf_rs::JointType::Fixed => children.push((child, frame, body, None)),
                    _ if self.on_path.contains(&ji) => {
                        let axis = Unit::new_normalize(frame.rotation * local.into_inner());
                        let point = frame.translation.vector;
                        let (kind, screw) = if j.joint_type == urdf_rs::JointType::Prismatic {
                            (JointKind::Prismatic, screw::prismatic(&axis))
                        } else {
                            (JointKind::Revolute, screw::revolute(&axis, &point))
                        };
                        let joint = Joint {
                            name: j.name.clone(),
                            kind,
                            continuous: j.joint_type == urdf_rs::JointType::Continuous,
                            axis,
                            point,
                            screw,
                            limits: limits_of(j),
                            parent: id,
                            child: id, // set when the child link is added
                        };
                        children.push((child, frame, body, Some(joint)));
                    }
                    _ => {
                        let value = match &j.mimic {
                            // A mimic joint follows its source (the Panda's second finger).
                            Some(m) => match self.urdf.joints.iter().find(|s| s.name == m.joint) {
                                Some(src) => {
                                    m.multiplier.unwrap_or(1.0) * held_value(src, self.held)?
                                        + m.offset.unwrap_or(0.0)
                                }
                                None => held_value(j, self.held)?,
                            },
                            None => held_value(j, self.held)?,
                        };
                        let motion = match j.joint_type {
                            urdf_rs::JointType::Prismatic => {
                                Pose::from_parts((local.into_inner() * value).into(), Default::default())
                            }
                            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                                Pose::from_parts(
                                    Default::default(),
                                    nalgebra::Rotation3::from_axis_angle(&local, value),
                                )
                            }
                            _ => Pose::identity(),
                        };
                        self.warnings.push(format!(
                            "joint `{}` ({}) is off the chain: held at {value}, its links move with `{}`",
                            j.name,
                            kind_name(&j.joint_type),
                            ul.name
                        ));
                        children.push((child, frame * motion, body, None));
                    }
                }
            }
            // Reversed, so the first child joint is walked first.
            stack.extend(children.into_iter().rev());
        }
        Ok(())
    }
}

/// The value an off-chain joint is held at: the one the options give, else 0 — or, when 0
/// is outside its limits, the limit nearest to 0. Floating, planar and spherical joints are
/// held at their origin.
fn held_value(j: &urdf_rs::Joint, held: &BTreeMap<String, f64>) -> Result<f64, UrdfError> {
    let lim = limits_of(j);
    match held.get(&j.name) {
        Some(&v) if lim.contains(v) => Ok(v),
        Some(&v) => Err(UrdfError::HeldOutsideLimits {
            joint: j.name.clone(),
            value: v,
            lower: lim.lower,
            upper: lim.upper,
        }),
        None if lim.contains(0.0) => Ok(0.0),
        None if lim.lower > 0.0 => Ok(lim.lower),
        None => Ok(lim.upper),
    }
}
