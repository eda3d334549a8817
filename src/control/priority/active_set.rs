//! The range-space active set of the prioritised solve (see the parent module): the working
//! set entered and left, its Schur complement factored row by row, its solve, and the
//! exchange of a constraint that cannot enter in stage 1.

use super::*;

impl Prioritised {
    /// The active-set iteration for the H held (`identity` or the factor `l`) and its
    /// unconstrained minimum x_u = H⁻¹ f (in `xu`), with the first `task` task rows as
    /// equalities. `true` when every constraint is met.
    pub(super) fn active_set(&mut self, task: usize) -> bool {
        let n = self.n;
        self.held.clear();
        self.held.resize(self.len(), false);
        self.active.clear();
        self.schur_rows = 0;
        // Equalities first (task rows, then equality constraints).
        for r in 0..task {
            if !self.enter(TASK + r) {
                return false;
            }
        }
        for i in 0..self.bound.len() {
            if self.equality[i] && !self.enter(i) {
                if task > 0 {
                    return false;
                }
                self.held[i] = true;
            }
        }
        let limit = 3 * (self.len() + n) + 8;
        for _ in 0..limit {
            self.solve_working();
            // An inequality that pulls the wrong way leaves.
            let k = self.active.len();
            let scale = self.lambda[..k].iter().fold(0.0_f64, |a, l| a.max(l.abs()));
            let leaving = (0..k)
                .filter(|&j| {
                    let i = self.active[j];
                    i < TASK && !self.is_equality(i) && self.lambda[j] < -1e-12 * scale
                })
                .min_by(|&a, &b| self.lambda[a].total_cmp(&self.lambda[b]));
            if let Some(j) = leaving {
                self.leave(j);
                continue;
            }
            match self.most_violated() {
                None => return self.rest_met(),
                Some(i) => {
                    if self.active.len() >= n || !self.enter(i) {
                        if task > 0 {
                            // The task exact: exchange it for an inequality of the working set
                            // it can replace, else the task yields (stage 2).
                            if self.exchange(i) {
                                continue;
                            }
                            return false;
                        }
                        self.held[i] = true;
                    }
                }
            }
        }
        false
    }

    /// Constraint `i`, violated, cannot enter the working set (it is full, or `i` depends on
    /// it): tries the working set's inequalities in the order of their multipliers (the least
    /// needed first), each taken out for `i`; the first whose solve then meets it stays out
    /// (`true`). Otherwise the working set is as it was, in another order (`false`).
    pub(super) fn exchange(&mut self, i: usize) -> bool {
        let k = self.active.len();
        let mut order = [(0usize, 0.0f64); crate::control::dense::MAX_DOF];
        let mut count = 0;
        for j in 0..k {
            let c = self.active[j];
            if c < TASK && !self.is_equality(c) && count < order.len() {
                order[count] = (c, self.lambda[j]);
                count += 1;
            }
        }
        order[..count].sort_by(|a, b| a.1.total_cmp(&b.1));
        for &(c, _) in &order[..count] {
            let Some(at) = self.active.iter().position(|&a| a == c) else {
                continue;
            };
            self.leave(at);
            if self.enter(i) {
                self.solve_working();
                if self.violation(c, &self.x) <= 0.0 {
                    return true;
                }
                let last = self.active.len() - 1;
                self.leave(last);
            }
            if !self.enter(c) {
                return false;
            }
        }
        false
    }

    /// Takes the constraint at position `j` out of the working set.
    pub(super) fn leave(&mut self, j: usize) {
        let (n, k) = (self.n, self.active.len());
        self.held[self.active.remove(j)] = false;
        self.whitened.copy_within((j + 1) * n..k * n, j * n);
        self.schur_rows = self.schur_rows.min(j);
    }

    /// The constraint outside the working set (and not set aside) that `x` violates most
    /// ([`Prioritised::violation`] > 0; the last of equal ones), in one pass over the rows
    /// and one over the boxes.
    pub(super) fn most_violated(&self) -> Option<usize> {
        let mut most: Option<(usize, f64)> = None;
        let mut consider = |i: usize, v: f64| {
            if v > 0.0 && most.is_none_or(|(_, m)| v >= m) {
                most = Some((i, v));
            }
        };
        let rows = self
            .rows
            .chunks_exact(self.n)
            .zip(&self.bound)
            .zip(&self.equality);
        for (i, ((a, &bound), &equality)) in rows.enumerate() {
            if self.held[i] {
                continue;
            }
            consider(i, miss(bound, equality, dot(a, &self.x)));
        }
        for (i, lower, upper) in self.box_sides(&self.x) {
            if !self.held[i] {
                consider(i, lower);
            }
            if !self.held[i + 1] {
                consider(i + 1, upper);
            }
        }
        most.map(|(i, _)| i)
    }

    /// Row `i` of the working-set numbering (task rows from [`TASK`]).
    pub(super) fn wrow(&self, i: usize) -> (&[f64], f64) {
        let n = self.n;
        if i >= TASK {
            let r = i - TASK;
            (&self.task[r * n..(r + 1) * n], self.rates[r])
        } else {
            (self.row(i), self.bound[i])
        }
    }

    /// Adds `i` to the working set if it keeps `A H⁻¹ Aᵀ` regular.
    pub(super) fn enter(&mut self, i: usize) -> bool {
        let n = self.n;
        let k = self.active.len();
        if k >= n {
            return false;
        }
        let mut t = std::mem::take(&mut self.step);
        match self.unit(i) {
            Some((j, sign, _)) => {
                t.fill(0.0);
                t[j] = sign;
            }
            None => t.copy_from_slice(self.wrow(i).0),
        }
        if !self.identity {
            lower_solve(&self.h_factor, n, n, &mut t);
        }
        self.whitened[k * n..(k + 1) * n].copy_from_slice(&t);
        self.step = t;
        self.active.push(i);
        if self.factor_schur() {
            if let Some(held) = self.held.get_mut(i) {
                *held = true;
            }
            true
        } else {
            self.active.pop();
            false
        }
    }

    /// `S = U Uᵀ` over the working set, factored in place (Cholesky, row by row): only the
    /// rows after those already factored for this working set (after an entry, its own row:
    /// the leading rows of a Cholesky factor depend on the leading block alone); `false` when
    /// dependent. Each entry is computed with the same operations in the same order as a
    /// factorisation from scratch.
    pub(super) fn factor_schur(&mut self) -> bool {
        let n = self.n;
        let k = self.active.len();
        for a in self.schur_rows..k {
            let (done, rest) = self.schur.split_at_mut(a * n);
            let row = &mut rest[..=a];
            let ua = &self.whitened[a * n..(a + 1) * n];
            for (b, sab) in row.iter_mut().enumerate() {
                *sab = dot(ua, &self.whitened[b * n..(b + 1) * n]);
            }
            for (j, lj) in done.chunks_exact(n).enumerate() {
                let s = row[..j].iter().zip(&lj[..j]).map(|(x, y)| x * y).sum::<f64>();
                row[j] = (row[j] - s) / lj[j];
            }
            let tolerance = if self.identity && self.active[a] < TASK {
                NO_AUTHORITY
            } else {
                DEPENDENT
            };
            let own = row[a];
            let d = own - row[..a].iter().map(|v| v.powi(2)).sum::<f64>();
            if d.is_nan() || d <= tolerance * own.max(f64::MIN_POSITIVE) {
                self.schur_rows = a;
                return false;
            }
            row[a] = d.sqrt();
        }
        self.schur_rows = k;
        true
    }

    /// λ and x for the working set (its Schur complement factored by the last change).
    pub(super) fn solve_working(&mut self) {
        let n = self.n;
        let k = self.active.len();
        if k == 0 || !self.factor_schur() {
            // An empty working set (or one `enter` did not build, which cannot happen): x_u.
            self.x.copy_from_slice(&self.unconstrained);
            self.schur_rows = self.schur_rows.min(k);
            return;
        }
        for j in 0..k {
            let i = self.active[j];
            self.gap[j] = match self.unit(i) {
                // `±e_joint · x_u`, as the dot product gives it.
                Some((joint, sign, b)) => b - sign * self.unconstrained[joint],
                None => {
                    let (a, b) = self.wrow(i);
                    b - dot(a, &self.unconstrained)
                }
            };
        }
        lower_solve(&self.schur, n, k, &mut self.gap[..k]);
        upper_solve(&self.schur, n, k, &mut self.gap[..k]);
        self.lambda[..k].copy_from_slice(&self.gap[..k]);
        // x = x_u + H⁻¹ Aᵀ λ = x_u + L⁻ᵀ (U λ).
        self.step.fill(0.0);
        for j in 0..k {
            let l = self.lambda[j];
            self.step
                .iter_mut()
                .zip(&self.whitened[j * n..(j + 1) * n])
                .for_each(|(t, u)| *t += l * u);
        }
        if !self.identity {
            upper_solve(&self.h_factor, n, n, &mut self.step);
        }
        self.x
            .iter_mut()
            .zip(self.unconstrained.iter().zip(&self.step))
            .for_each(|(x, (a, b))| *x = a + b);
    }
}
