//! Davies' method, the general path: the kinematic graph of the robot and its Assur virtual
//! chains, spanning tree and circuits, the network matrix N (Eq. 8–9, 24), the joint roles
//! (Eq. 10–13), the 3P3R task and collision chains (Eq. 22–23), reciprocal screws and the
//! annihilator K (Eq. 14–15, 28–29), the extended-Jacobian solve (Eq. 12, 16–19) and the
//! P6R's closed forms (Eq. 31–32). It is the oracle of the tests and the engine of
//! `assur analyze`; the control tick uses the written-out rows of [`crate::control::extended`].

pub mod annihilator;
pub mod graph;
pub mod mechanism;
pub mod p6r;
pub mod partition;
pub mod solver;
pub mod system;
pub mod virtual_chain;
