//! Closed forms for the seed's P6R with the plane collision chain at the elbow (seed Eq. 31–32,
//! with DESIGN §1 correction 2), and a parameterised P6R model to test them against.
//!
//! Postures are `q = [L1, θ2, θ3, θ4, θ5, θ6, θ7]`.

use nalgebra::Vector3;
use serde::Serialize;

use crate::davies::virtual_chain::{CollisionChain, plane_frame};
use crate::kinematics::{JointKind, LinkId, Robot};
use crate::spatial::screw::{self, Screw};

/// The P6R's dimensions (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dims {
    /// Length of link 2.
    pub a2: f64,
    /// Length of link 3.
    pub a3: f64,
    /// Length of link 4.
    pub a4: f64,
    /// Offset of the wrist centre below link 4.
    pub d4: f64,
}

impl Dims {
    /// The reference dimensions of DESIGN §2 (those of `urdf/p6r.urdf`).
    pub const REFERENCE: Dims = Dims {
        a2: 0.60,
        a3: 0.50,
        a4: 0.30,
        d4: 0.10,
    };
}

/// The four factors of Eq. 31 (corrected).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Factors {
    /// sin θ3 (links 2 and 3 aligned when 0).
    pub s3: f64,
    /// sin θ6 (wrist axes 5 and 7 aligned when 0).
    pub s6: f64,
    /// a2 + a3 c3 + a4 c34 (wrist centre at distance d4 from the $2 axis when 0).
    pub f3: f64,
    /// u·y4, the plane normal against the y axis of link 4 (collision direction out of reach
    /// of the self-motion when 0).
    pub u_dot_y4: f64,
}

/// The singular families of Eq. 31.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// s3 = 0.
    ElbowAligned,
    /// s6 = 0.
    WristAligned,
    /// a2 + a3 c3 + a4 c34 = 0.
    WristCentreOnAxis2,
    /// u ⟂ y4.
    CollisionDirectionUnreachable,
}

impl Family {
    /// The four families, in the order of Eq. 31's factors.
    pub const ALL: [Family; 4] = [
        Family::ElbowAligned,
        Family::WristAligned,
        Family::WristCentreOnAxis2,
        Family::CollisionDirectionUnreachable,
    ];
}

/// A set of singular families (a small bit set: no allocation), listed in the order of
/// [`Family::ALL`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Families(u8);

impl Families {
    /// Whether no family is in the set.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }

    /// Adds `f`.
    pub fn insert(&mut self, f: Family) {
        self.0 |= 1 << f as u8;
    }

    /// Whether `f` is in the set.
    pub fn contains(&self, f: Family) -> bool {
        self.0 & (1 << f as u8) != 0
    }

    /// The families in the set.
    pub fn iter(&self) -> impl Iterator<Item = Family> + '_ {
        Family::ALL.into_iter().filter(|f| self.contains(*f))
    }
}

impl FromIterator<Family> for Families {
    fn from_iter<I: IntoIterator<Item = Family>>(iter: I) -> Self {
        let mut s = Families::default();
        iter.into_iter().for_each(|f| s.insert(f));
        s
    }
}

impl Serialize for Families {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

/// Normal of the seed's plane, `u = Rx(θx) Ry(θy) ẑ` (Eq. 32).
pub fn plane_normal(theta_x: f64, theta_y: f64) -> Vector3<f64> {
    plane_frame(theta_x, theta_y) * Vector3::z()
}

/// The y axis of link 4 in the base frame, `(−c2 s34, c34, −s2 s34)`.
pub fn y4(q: &[f64; 7]) -> Vector3<f64> {
    let (s2, c2) = q[1].sin_cos();
    let (s34, c34) = (q[2] + q[3]).sin_cos();
    Vector3::new(-c2 * s34, c34, -s2 * s34)
}

/// The factors of Eq. 31 at posture `q` and plane angles `(θx, θy)`.
pub fn factors(dims: &Dims, q: &[f64; 7], theta_x: f64, theta_y: f64) -> Factors {
    let c3 = q[2].cos();
    let c34 = (q[2] + q[3]).cos();
    Factors {
        s3: q[2].sin(),
        s6: q[5].sin(),
        f3: dims.a2 + dims.a3 * c3 + dims.a4 * c34,
        u_dot_y4: plane_normal(theta_x, theta_y).dot(&y4(q)),
    }
}

/// Eq. 31, corrected (DESIGN §1, correction 2):
/// `det(K N_sa) = −a3 a4 (a2 + a3 c3 + a4 c34) s3 s6 (s_ly c2 s34 + s_lx c_ly c34 + c_lx c_ly s2 s34)`,
/// where the last factor equals `−u·y4`.
pub fn det_closed_form(dims: &Dims, q: &[f64; 7], theta_x: f64, theta_y: f64) -> f64 {
    let f = factors(dims, q, theta_x, theta_y);
    -dims.a3 * dims.a4 * f.f3 * f.s3 * f.s6 * (-f.u_dot_y4)
}

/// The families whose factor is below `tol` in magnitude.
pub fn families(f: &Factors, tol: f64) -> Families {
    [
        (f.s3, Family::ElbowAligned),
        (f.s6, Family::WristAligned),
        (f.f3, Family::WristCentreOnAxis2),
        (f.u_dot_y4, Family::CollisionDirectionUnreachable),
    ]
    .into_iter()
    .filter(|(v, _)| v.abs() < tol)
    .map(|(_, fam)| fam)
    .collect()
}

/// A P6R URDF with the given dimensions (no geometry, generous limits), built like
/// `urdf/p6r.urdf`.
pub fn urdf_text(dims: &Dims) -> String {
    let j = |name: &str, kind: &str, parent: &str, child: &str, xyz: [f64; 3], axis: &str| {
        format!(
            r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="{} {} {}"/><axis xyz="{axis}"/><limit lower="-10" upper="10" effort="1" velocity="10"/></joint>"#,
            xyz[0], xyz[1], xyz[2]
        )
    };
    let links: String = [
        "base_link",
        "link1",
        "link2",
        "link3",
        "link4",
        "link5",
        "link6",
        "link7",
    ]
    .iter()
    .map(|l| format!(r#"<link name="{l}"/>"#))
    .collect();
    let joints = [
        j("j1", "prismatic", "base_link", "link1", [0.0; 3], "0 -1 0"),
        j("j2", "revolute", "link1", "link2", [0.0; 3], "0 -1 0"),
        j("j3", "revolute", "link2", "link3", [dims.a2, 0.0, 0.0], "0 0 1"),
        j("j4", "revolute", "link3", "link4", [dims.a3, 0.0, 0.0], "0 0 1"),
        j(
            "j5",
            "revolute",
            "link4",
            "link5",
            [dims.a4, 0.0, -dims.d4],
            "1 0 0",
        ),
        j("j6", "revolute", "link5", "link6", [0.0; 3], "0 0 1"),
        j("j7", "revolute", "link6", "link7", [0.0; 3], "1 0 0"),
    ]
    .concat();
    format!(r#"<?xml version="1.0"?><robot name="p6r">{links}{joints}</robot>"#)
}

/// The zero-posture screws of the P6R's joints in the base frame (Table 1): the rail along
/// −y, $2 about −y at the rail, $3 and $4 about z at joints 3 and 4, the wrist $5 (x), $6 (z),
/// $7 (x) at the wrist centre.
pub fn table1_screws(dims: &Dims) -> [Screw; 7] {
    let (x, y, z) = (Vector3::x_axis(), -Vector3::y_axis(), Vector3::z_axis());
    let wrist = Vector3::new(dims.a2 + dims.a3 + dims.a4, 0.0, -dims.d4);
    [
        screw::prismatic(&y),
        screw::revolute(&y, &Vector3::zeros()),
        screw::revolute(&z, &Vector3::new(dims.a2, 0.0, 0.0)),
        screw::revolute(&z, &Vector3::new(dims.a2 + dims.a3, 0.0, 0.0)),
        screw::revolute(&x, &wrist),
        screw::revolute(&z, &wrist),
        screw::revolute(&x, &wrist),
    ]
}

/// Recognises a P6R: seven joints named `j1`…`j7` (a prismatic one, then revolute ones)
/// whose zero-posture screws equal [`table1_screws`] for the dimensions read off the joint
/// positions. Returns those dimensions. Allocation-free.
pub fn detect(robot: &Robot) -> Option<Dims> {
    let names = ["j1", "j2", "j3", "j4", "j5", "j6", "j7"];
    if robot.dof() != 7 || robot.joints.iter().zip(names).any(|(j, n)| j.name != n) {
        return None;
    }
    let p = |i: usize| robot.joints[i].point;
    let dims = Dims {
        a2: p(2).x,
        a3: p(3).x - p(2).x,
        a4: p(4).x - p(3).x,
        d4: -p(4).z,
    };
    let kinds_match = robot
        .joints
        .iter()
        .enumerate()
        .all(|(i, j)| (j.kind == JointKind::Prismatic) == (i == 0));
    let same = kinds_match
        && robot
            .joints
            .iter()
            .zip(table1_screws(&dims))
            .all(|(a, b)| (a.screw - b).amax() < 1e-9);
    same.then_some(dims)
}

/// The seed's elbow attachment: link 3 (`link3`) where the $4 axis meets it, i.e. the
/// position of joint `j4` in link 3's frame (`(a3, 0, 0)`).
pub fn elbow(robot: &Robot) -> Result<(LinkId, Vector3<f64>), crate::kinematics::KinematicsError> {
    let link = robot.link_id("link3")?;
    let j4 = robot.joint(robot.joint_id("j4")?);
    let local = robot
        .link(link)
        .zero_pose
        .inverse_transform_point(&j4.point.into());
    Ok((link, local.coords))
}

/// The seed's collision chain: from the plane with angles `(θx, θy)` to the elbow.
pub fn elbow_chain(
    robot: &Robot,
    theta_x: f64,
    theta_y: f64,
) -> Result<CollisionChain, crate::kinematics::KinematicsError> {
    let (link, local_point) = elbow(robot)?;
    Ok(CollisionChain {
        link,
        local_point,
        frame: plane_frame(theta_x, theta_y),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn other_robots_are_not_taken_for_a_p6r() {
        let mut r = crate::io::urdf::p6r(&Dims::REFERENCE).unwrap();
        r.joints[4].screw[0] = 0.0;
        r.joints[4].screw[1] = 1.0;
        assert!(detect(&r).is_none());
    }

    #[test]
    fn table1_screws_are_those_of_the_parameterised_urdf() {
        for dims in [
            Dims::REFERENCE,
            Dims {
                a2: 0.4,
                a3: 0.7,
                a4: 0.2,
                d4: 0.05,
            },
        ] {
            let r = crate::io::urdf::p6r(&dims).unwrap();
            for (j, s) in r.joints.iter().zip(table1_screws(&dims)) {
                assert!((j.screw - s).amax() < 1e-12, "{}: {} vs {}", j.name, j.screw, s);
            }
            let d = detect(&r).unwrap();
            assert!(
                (d.a2 - dims.a2).abs()
                    + (d.a3 - dims.a3).abs()
                    + (d.a4 - dims.a4).abs()
                    + (d.d4 - dims.d4).abs()
                    < 1e-12
            );
        }
    }
}
