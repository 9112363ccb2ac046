//! Time-varying discrete LQR gains along a reference window.
//!
//! With `A_k = df/dx`, `B_k = df/du` at `(x_ref_k, u_ref_k, d = 0)` and diagonal weights,
//! the undiscounted backward Riccati recursion
//!
//! ```text
//!   P_N = Q_f,
//!   K_k = (R + B_k' P_{k+1} B_k)^-1 B_k' P_{k+1} A_k,
//!   P_k = Q + A_k' P_{k+1} (A_k - B_k K_k),          k = N-1, .., 0,
//! ```
//!
//! gives the feedback `du = -K_k dx` of the covariance propagation. The gains are data of
//! the OCP, computed once per MPC call, not functions of the decision variables.
//!
//! The `nu x nu` system of each stage is solved by a Cholesky factorisation written out
//! here rather than `faer`'s: `faer`'s LLT rounds differently, which moves the robust
//! NMPC's closed loop at the level of the solver's tolerance and with it every published
//! number of the study (tried: the quick study then has one failed policy solve more on
//! a learning seed).

use rnmpc_model::Dynamics;

/// Writes `K_0..K_{N-1}` (each row-major `nu x nx`) into `gains` (length `N nu nx`).
///
/// `x_ref` holds `N + 1` states (only the first `N` are used), `u_ref` `N` inputs.
/// Returns `false` if `R + B' P B` lost positive definiteness (then `gains` is zero).
#[allow(clippy::too_many_arguments)] // the model, the window, three weights, the output
pub fn lqr_gains<F: Dynamics + ?Sized>(
    model: &F,
    horizon: usize,
    x_ref: &[f64],
    u_ref: &[f64],
    state_weights: &[f64],
    input_weights: &[f64],
    terminal_weights: &[f64],
    gains: &mut [f64],
) -> bool {
    let dims = model.dims();
    let (nx, nu, nd) = (dims.nx, dims.nu, dims.nd);
    let mut p = vec![0.0; nx * nx];
    for i in 0..nx {
        p[i * nx + i] = terminal_weights[i];
    }
    let d = vec![0.0; nd];
    let (mut xn, mut a, mut b, mut jd) = (
        vec![0.0; nx],
        vec![0.0; nx * nx],
        vec![0.0; nx * nu],
        vec![0.0; nx * nd],
    );
    let (mut pb, mut pa, mut s, mut rhs) = (
        vec![0.0; nx * nu],
        vec![0.0; nx * nx],
        vec![0.0; nu * nu],
        vec![0.0; nu * nx],
    );
    for k in (0..horizon).rev() {
        model.jacobians(
            &x_ref[k * nx..(k + 1) * nx],
            &u_ref[k * nu..(k + 1) * nu],
            &d,
            &mut xn,
            &mut a,
            &mut b,
            &mut jd,
        );
        // PB = P B (nx x nu), PA = P A (nx x nx)
        for i in 0..nx {
            for j in 0..nu {
                pb[i * nu + j] = (0..nx).map(|l| p[i * nx + l] * b[l * nu + j]).sum();
            }
            for j in 0..nx {
                pa[i * nx + j] = (0..nx).map(|l| p[i * nx + l] * a[l * nx + j]).sum();
            }
        }
        // S = R + B' P B, rhs = B' P A
        for i in 0..nu {
            for j in 0..nu {
                s[i * nu + j] = (0..nx).map(|l| b[l * nu + i] * pb[l * nu + j]).sum();
            }
            s[i * nu + i] += input_weights[i];
            for j in 0..nx {
                rhs[i * nx + j] = (0..nx).map(|l| b[l * nu + i] * pa[l * nx + j]).sum();
            }
        }
        let kk = &mut gains[k * nu * nx..(k + 1) * nu * nx];
        if !cholesky_solve(nu, &mut s, &rhs, nx, kk) {
            gains.iter_mut().for_each(|g| *g = 0.0);
            return false;
        }
        // P = Q + A' P (A - B K) = Q + A' (PA - PB K)
        let mut next = vec![0.0; nx * nx];
        for i in 0..nx {
            for j in 0..nx {
                let mut acc = 0.0;
                for l in 0..nx {
                    let pabk = pa[l * nx + j]
                        - (0..nu)
                            .map(|c| pb[l * nu + c] * kk[c * nx + j])
                            .sum::<f64>();
                    acc += a[l * nx + i] * pabk;
                }
                next[i * nx + j] = acc;
            }
            next[i * nx + i] += state_weights[i];
        }
        for i in 0..nx {
            for j in 0..nx {
                p[i * nx + j] = 0.5 * (next[i * nx + j] + next[j * nx + i]);
            }
        }
    }
    true
}

/// Solves `S X = B` for SPD `S` (`n x n`, overwritten by its Cholesky factor) and
/// `B` (`n x m`); `X` into `out`. Returns `false` if `S` is not positive definite.
fn cholesky_solve(n: usize, s: &mut [f64], b: &[f64], m: usize, out: &mut [f64]) -> bool {
    for j in 0..n {
        let mut d = s[j * n + j];
        for k in 0..j {
            d -= s[j * n + k] * s[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        s[j * n + j] = d;
        for i in j + 1..n {
            let mut v = s[i * n + j];
            for k in 0..j {
                v -= s[i * n + k] * s[j * n + k];
            }
            s[i * n + j] = v / d;
        }
    }
    for c in 0..m {
        // forward: L y = b
        for i in 0..n {
            let mut v = b[i * m + c];
            for k in 0..i {
                v -= s[i * n + k] * out[k * m + c];
            }
            out[i * m + c] = v / s[i * n + i];
        }
        // backward: L' x = y
        for i in (0..n).rev() {
            let mut v = out[i * m + c];
            for k in i + 1..n {
                v -= s[k * n + i] * out[k * m + c];
            }
            out[i * m + c] = v / s[i * n + i];
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rnmpc_model::{Dims, Scalar};

    /// Scalar `x+ = x + u`: the Riccati recursion has a closed form.
    struct Integrator;
    impl Dynamics for Integrator {
        fn dims(&self) -> Dims {
            Dims {
                nx: 1,
                nu: 1,
                nd: 1,
            }
        }
        fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], out: &mut [S]) {
            out[0] = x[0] + u[0] + d[0];
        }
    }

    #[test]
    fn scalar_riccati_by_hand() {
        // P_2 = 1; K_1 = P/(1+P) = 1/2, P_1 = 1 + P (1 - K) = 1.5;
        // K_0 = 1.5 / 2.5 = 0.6.
        let mut k = [0.0; 2];
        assert!(lqr_gains(
            &Integrator,
            2,
            &[0.0; 3],
            &[0.0; 2],
            &[1.0],
            &[1.0],
            &[1.0],
            &mut k
        ));
        assert!(
            (k[1] - 0.5).abs() < 1e-15 && (k[0] - 0.6).abs() < 1e-15,
            "{k:?}"
        );
    }

    #[test]
    fn cholesky_solve_two_by_two() {
        let mut s = [4.0, 2.0, 2.0, 3.0];
        let mut x = [0.0; 2];
        assert!(cholesky_solve(2, &mut s, &[2.0, 1.0], 1, &mut x));
        // [[4,2],[2,3]] x = [2,1] -> x = [0.5, 0]
        assert!((x[0] - 0.5).abs() < 1e-15 && x[1].abs() < 1e-15);
        let mut bad = [1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(2, &mut bad, &[1.0, 1.0], 1, &mut x));
    }
}
