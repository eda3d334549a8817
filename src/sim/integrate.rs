//! Integration of the joint rates (explicit Euler and classical RK4).
//!
//! The rate function is evaluated at intermediate postures, each time closing the circuits
//! again (kinematics, screws, solve): with pose feedback in the task rates this is the
//! closed-loop screw integration of the seed's §2.2 (after Simas et al. 2009).

use serde::{Deserialize, Serialize};

/// Integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// `q ← q + dt f(t, q)`.
    Euler,
    /// Classical fourth-order Runge–Kutta.
    #[default]
    Rk4,
}

/// The stage buffers of one integration step, allocated once.
#[derive(Clone, Debug)]
pub struct Stages {
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
}

impl Stages {
    /// Buffers for `n` joints.
    pub fn new(n: usize) -> Self {
        Stages {
            k2: vec![0.0; n],
            k3: vec![0.0; n],
            k4: vec![0.0; n],
            tmp: vec![0.0; n],
        }
    }
}

/// Advances `q` by one step `dt` from time `t`, given the rates at the start `k1 = f(t, q)`
/// and the rate function `f(t, q, out)` for the other stages.
///
/// On error `q` is left unchanged.
pub fn step<E>(
    integrator: Integrator,
    t: f64,
    dt: f64,
    q: &mut [f64],
    stages: &mut Stages,
    k1: &[f64],
    mut f: impl FnMut(f64, &[f64], &mut [f64]) -> Result<(), E>,
) -> Result<(), E> {
    let n = q.len();
    match integrator {
        Integrator::Euler => {
            q.iter_mut().zip(k1).for_each(|(a, b)| *a += dt * b);
        }
        Integrator::Rk4 => {
            let Stages { k2, k3, k4, tmp } = stages;
            let add = |tmp: &mut [f64], q: &[f64], k: &[f64], h: f64| {
                tmp.iter_mut()
                    .zip(q.iter().zip(k))
                    .for_each(|(t, (a, b))| *t = a + h * b);
            };
            add(tmp, q, k1, 0.5 * dt);
            f(t + 0.5 * dt, tmp, k2)?;
            add(tmp, q, k2, 0.5 * dt);
            f(t + 0.5 * dt, tmp, k3)?;
            add(tmp, q, k3, dt);
            f(t + dt, tmp, k4)?;
            for i in 0..n {
                q[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    Ok(())
}
