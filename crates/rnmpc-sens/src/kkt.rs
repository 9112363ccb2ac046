//! An independent assembly of the final KKT system, factorised by sparse LU with partial
//! pivoting after symmetric equilibration: the fallback when the solver's own final
//! factorisation is unavailable (a zero pivot in its pivot-free LDL^T ordering).
//!
//! At the solution `(x, lambda, z_l, z_u)`:
//!
//! ```text
//!   K = [ H + Sigma_x   J'  ]     Sigma_x = z_l / (x - x_l) + z_u / (x_u - x),
//!       [ J            -D_g ]     D_g = dist(g, active bound) / |lambda|  (0 on equalities),
//! ```
//!
//! over the free variables and the rows with some finite bound (a row whose multiplier is
//! exactly zero and whose value is off its bounds is dropped: `dlambda = 0`). With
//! `S = diag(s)` from a few Ruiz sweeps (`s_i <- s_i / sqrt(max_j |(SKS)_ij|)`), the system
//! `(S K S) y = S b`, `x = S y` is solved by LU, and two steps of iterative refinement
//! against the unscaled `K` follow.

use std::collections::BTreeMap;

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, MatMut};
use rnmpc_ocp::nlp::{Nlp, Solution};

/// The assembled and factorised system.
pub struct OwnKkt {
    n: usize,
    m: usize,
    /// Unknown index of each variable (`None` for fixed ones).
    var_index: Vec<Option<usize>>,
    /// Unknown index of each row (`None` for dropped rows).
    row_index: Vec<Option<usize>>,
    dim: usize,
    /// The unscaled matrix, full (both triangles), as `(row, col) -> value`.
    entries: Vec<(usize, usize, f64)>,
    norm: f64,
    scale: Vec<f64>,
    lu: faer::sparse::linalg::solvers::Lu<usize, f64>,
}

impl std::fmt::Debug for OwnKkt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OwnKkt").field("dim", &self.dim).finish()
    }
}

impl OwnKkt {
    /// Assembles and factorises `K` for `problem` at `solution`. Returns `None` if the
    /// problem cannot be evaluated there or the matrix is singular.
    pub fn new<P: Nlp + ?Sized>(problem: &mut P, solution: &Solution) -> Option<Self> {
        let (n, m) = (problem.num_variables(), problem.num_constraints());
        let x = &solution.x;
        let lambda = &solution.lambda;
        let (mut x_l, mut x_u, mut g_l, mut g_u) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; m], vec![0.0; m]);
        problem.bounds(&mut x_l, &mut x_u, &mut g_l, &mut g_u);
        let inf = rnmpc_ocp::nlp::INFINITE_BOUND;
        let mut var_index = vec![None; n];
        let mut dim = 0;
        for j in 0..n {
            if x_l[j] != x_u[j] {
                var_index[j] = Some(dim);
                dim += 1;
            }
        }
        let mut g = vec![0.0; m];
        problem.constraints(x, &mut g).ok()?;
        let mut row_index = vec![None; m];
        let mut d_g = vec![0.0; m];
        for i in 0..m {
            let (lo, hi) = (g_l[i] > -inf, g_u[i] < inf);
            if !lo && !hi {
                continue;
            }
            if g_l[i] == g_u[i] {
                row_index[i] = Some(dim);
                dim += 1;
                continue;
            }
            let dist = if lambda[i] > 0.0 && hi {
                (g_u[i] - g[i]).max(0.0)
            } else if lambda[i] < 0.0 && lo {
                (g[i] - g_l[i]).max(0.0)
            } else {
                f64::INFINITY
            };
            let d = dist / lambda[i].abs();
            if d.is_finite() {
                d_g[i] = d;
                row_index[i] = Some(dim);
                dim += 1;
            }
        }
        let mut acc: BTreeMap<(usize, usize), f64> = BTreeMap::new();
        let mut add = |r: usize, c: usize, v: f64| {
            *acc.entry((r, c)).or_insert(0.0) += v;
        };
        let nh = problem.hessian_nnz();
        let (mut hr, mut hc, mut hv) = (vec![0; nh], vec![0; nh], vec![0.0; nh]);
        problem.hessian_structure(&mut hr, &mut hc);
        problem.hessian_values(x, 1.0, lambda, &mut hv).ok()?;
        for t in 0..nh {
            if let (Some(a), Some(b)) = (var_index[hr[t]], var_index[hc[t]]) {
                add(a, b, hv[t]);
                if a != b {
                    add(b, a, hv[t]);
                }
            }
        }
        for j in 0..n {
            if let Some(a) = var_index[j] {
                let mut s = 0.0;
                if x_l[j] > -inf {
                    s += solution.z_l[j] / (x[j] - x_l[j]).max(f64::MIN_POSITIVE);
                }
                if x_u[j] < inf {
                    s += solution.z_u[j] / (x_u[j] - x[j]).max(f64::MIN_POSITIVE);
                }
                add(a, a, s);
            }
        }
        let nj = problem.jacobian_nnz();
        let (mut jr, mut jc, mut jv) = (vec![0; nj], vec![0; nj], vec![0.0; nj]);
        problem.jacobian_structure(&mut jr, &mut jc);
        problem.jacobian_values(x, &mut jv).ok()?;
        for t in 0..nj {
            if let (Some(r), Some(c)) = (row_index[jr[t]], var_index[jc[t]]) {
                add(r, c, jv[t]);
                add(c, r, jv[t]);
            }
        }
        for i in 0..m {
            if let Some(r) = row_index[i] {
                add(r, r, -d_g[i]);
            }
        }
        let entries: Vec<(usize, usize, f64)> = acc
            .into_iter()
            .filter(|(_, v)| *v != 0.0)
            .map(|((r, c), v)| (r, c, v))
            .collect();
        if entries.iter().any(|e| !e.2.is_finite()) {
            return None;
        }
        // Ruiz equilibration.
        let mut scale = vec![1.0; dim];
        for _ in 0..8 {
            let mut rowmax = vec![0.0f64; dim];
            for &(r, c, v) in &entries {
                rowmax[r] = rowmax[r].max((scale[r] * v * scale[c]).abs());
            }
            for i in 0..dim {
                if rowmax[i] > 0.0 {
                    scale[i] /= rowmax[i].sqrt();
                }
            }
        }
        let triplets: Vec<Triplet<usize, usize, f64>> = entries
            .iter()
            .map(|&(r, c, v)| Triplet::new(r, c, scale[r] * v * scale[c]))
            .collect();
        let mat = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &triplets).ok()?;
        let lu = mat.sp_lu().ok()?;
        let norm = entries.iter().fold(0.0f64, |a, e| a.max(e.2.abs()));
        Some(Self {
            norm,
            n,
            m,
            var_index,
            row_index,
            dim,
            entries,
            scale,
            lu,
        })
    }

    fn multiply(&self, v: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for &(r, c, val) in &self.entries {
            out[r] += val * v[c];
        }
    }

    /// Solves `K [dx; dlambda] = [r_x; r_g]` in place (original numbering; fixed variables
    /// and dropped rows get 0). Returns the relative residual.
    pub fn solve(&self, r_x: &mut [f64], r_g: &mut [f64]) -> f64 {
        debug_assert_eq!((r_x.len(), r_g.len()), (self.n, self.m));
        let mut b = vec![0.0; self.dim];
        for j in 0..self.n {
            if let Some(a) = self.var_index[j] {
                b[a] = r_x[j];
            }
        }
        for i in 0..self.m {
            if let Some(a) = self.row_index[i] {
                b[a] = r_g[i];
            }
        }
        let mut x = vec![0.0; self.dim];
        let mut r = b.clone();
        let mut kx = vec![0.0; self.dim];
        let bnorm = b.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut residual = f64::INFINITY;
        for _step in 0..3 {
            let mut y = Mat::<f64>::zeros(self.dim, 1);
            for i in 0..self.dim {
                y[(i, 0)] = self.scale[i] * r[i];
            }
            let ym: MatMut<'_, f64> = y.as_mut();
            self.lu.solve_in_place(ym);
            for i in 0..self.dim {
                x[i] += self.scale[i] * y[(i, 0)];
            }
            self.multiply(&x, &mut kx);
            for i in 0..self.dim {
                r[i] = b[i] - kx[i];
            }
            let rn = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let xn = x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            residual = rn / (bnorm + self.norm * xn).max(f64::MIN_POSITIVE);
            if residual < 1e-15 {
                break;
            }
        }
        for j in 0..self.n {
            r_x[j] = self.var_index[j].map_or(0.0, |a| x[a]);
        }
        for i in 0..self.m {
            r_g[i] = self.row_index[i].map_or(0.0, |a| x[a]);
        }
        residual
    }
}
