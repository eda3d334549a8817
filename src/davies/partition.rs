//! Roles of the joints and the partitions of the network matrix (seed Eq. 10–13).
//!
//! Every joint is *primary* (its rate is commanded: the task joints, `z_c`), *secondary
//! active* (solved for: the robot's joints) or *secondary passive* (eliminated by the
//! annihilator: the remaining virtual joints).

use thiserror::Error;

use crate::davies::graph::EdgeId;

/// The role of a joint in the solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Commanded rate (`q̇_p`).
    Primary,
    /// Solved for (`q̇_sa`).
    Active,
    /// Eliminated by reciprocal screws (`q̇_sp`).
    Passive,
}

/// Problems with a role assignment.
#[derive(Debug, Error, PartialEq)]
pub enum PartitionError {
    /// The same joint was given two different roles.
    #[error("joint {edge:?} is given two roles: {first:?} and {second:?}")]
    TwoRoles {
        /// The joint.
        edge: EdgeId,
        /// First role given.
        first: Role,
        /// Second role given.
        second: Role,
    },
    /// A joint was given no role.
    #[error("joint {0:?} has no role")]
    NoRole(EdgeId),
    /// An assignment names a joint that does not exist.
    #[error("joint {edge:?} does not exist (the graph has {edges} joints)")]
    NoSuchJoint {
        /// The joint.
        edge: EdgeId,
        /// Joint count.
        edges: usize,
    },
}

/// The column index sets of N: primary (Eq. 10), secondary active and passive (Eq. 13).
#[derive(Clone, Debug, PartialEq)]
pub struct Partition {
    /// Role of every joint, by edge index.
    pub roles: Vec<Role>,
    /// Primary joints, in edge order.
    pub primary: Vec<EdgeId>,
    /// Secondary active joints, in edge order.
    pub active: Vec<EdgeId>,
    /// Secondary passive joints, in edge order.
    pub passive: Vec<EdgeId>,
}

impl Partition {
    /// Builds the partition from one role per joint of a graph with `edges` joints.
    pub fn new(edges: usize, assignments: &[(EdgeId, Role)]) -> Result<Self, PartitionError> {
        let mut roles: Vec<Option<Role>> = vec![None; edges];
        for &(edge, role) in assignments {
            let slot = roles
                .get_mut(edge.0)
                .ok_or(PartitionError::NoSuchJoint { edge, edges })?;
            match *slot {
                Some(first) if first != role => {
                    return Err(PartitionError::TwoRoles {
                        edge,
                        first,
                        second: role,
                    });
                }
                _ => *slot = Some(role),
            }
        }
        let roles: Vec<Role> = roles
            .into_iter()
            .enumerate()
            .map(|(i, r)| r.ok_or(PartitionError::NoRole(EdgeId(i))))
            .collect::<Result<_, _>>()?;
        let pick =
            |want: Role| -> Vec<EdgeId> { (0..edges).filter(|&i| roles[i] == want).map(EdgeId).collect() };
        Ok(Partition {
            primary: pick(Role::Primary),
            active: pick(Role::Active),
            passive: pick(Role::Passive),
            roles,
        })
    }

    /// Secondary joints (active then passive), the columns of N_s (Eq. 10).
    pub fn secondary(&self) -> Vec<EdgeId> {
        self.active.iter().chain(&self.passive).copied().collect()
    }
}
