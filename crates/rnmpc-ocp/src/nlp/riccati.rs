//! The Riccati backend of the KKT system: for a problem whose stages have an optimal
//! control problem's structure, the Newton matrix factorised as a backward Riccati
//! recursion on small dense blocks, with the sparse backend ([`Ldlt`]) as the exact
//! fallback of a factorisation the recursion cannot take.
//!
//! **Structure** (checked by the analysis from the pattern and the stage of every node,
//! stages numbered `0..K`). The nodes of stage `k` split into
//!
//! * the *defining rows* `D_k`: rows with exactly one neighbour in stage `k`, a variable,
//!   and every other neighbour a variable of stage `k - 1` (at stage 0: rows with one
//!   neighbour); their own-stage neighbours, all distinct, are the stage's *states*
//!   `S_k` (`x_k` and `Sigma_k` of the OCP, defined by the dynamics and covariance rows;
//!   `x_0` by the initial rows);
//! * the *leaf rows* `R_k`: the other rows, whose neighbours are all variables of stage
//!   `k` (the obstacle rows);
//! * the *leaf variables* `Z_k`: variables outside `S_k` whose neighbours are all leaf
//!   rows (the slacks `zeta_k`);
//! * the *inputs* `U_k`: the other variables of stage `k`.
//!
//! `V_k = S_k + U_k` may be adjacent to `V_k`, `R_k` and `D_{k+1}` only. So, with
//! `E_k` the diagonal of the defining rows' entries on their states and `C_k` their
//! entries on `V_{k-1}`, the stage's part of `K` is
//!
//! ```text
//!   [ Z_zz  Z_zr'              ]
//!   [ Z_zr  -Delta   K_rv      ]        zeta, obstacle rows
//!   [       K_rv'    P_k   E_k ]        (x, u, Sigma) and
//!   [                E_k   0    C_k ]   the rows that define x_k, Sigma_k
//! ```
//!
//! and eliminating it is one step of a Riccati recursion: the leaf variables (1x1
//! pivots), the leaf rows (a dense `L D L'` of their Schur block, then
//! `P_k -= K_rv' R^-1 K_rv`), the inputs (`P_uu = L D L'`, then
//! `P'_k = P_ss - P_su P_uu^-1 P_us`), and the states with their defining rows, whose
//! block `[[P'_k, E_k], [E_k, 0]]` has the inertia `(|S_k|, |S_k|)` whatever `P'_k` is
//! and passes `C~_k' P'_k C~_k` (`C~_k = E_k^-1 C_k`) to `P_{k-1}`: the cost-to-go
//! `A' P A`. Every pivot's sign is counted, so the inertia is exact (Haynsworth), as the
//! interior-point iteration's inertia correction needs.
//!
//! **Fallback.** The recursion pivots without choice. A factorisation in which a pivot
//! is zero, or a defining row carries a diagonal (the inertia correction's `-delta_c`),
//! is handed whole to the sparse backend analysed alongside, and the solves use that
//! factor until the next factorisation; [`RiccatiLdlt::fallbacks`] counts them.
//!
//! **Cost.** Per stage about `|V|^2 |R| + |S|^2 |V_prev| + |V_prev|^2 |S|` multiply-adds
//! (about 2.6e3 for the robot's robust OCP: `|S| = 9`, `|U| = 2`, `|R| = 3`), linear in
//! the horizon. All buffers are allocated by the analysis.

use pulp::Simd;

use super::kkt::NONE;
use super::ldlt::Ldlt;
use super::linear_solver::{FactorOutcome, Inertia, KktPattern, LinearSolver};
use super::types::SolverError;

/// Where a slot of `K` goes in the stage blocks.
#[derive(Debug, Clone, Copy)]
enum Dest {
    /// Entry `(a, b)` of `P_k` (and `(b, a)`).
    P(u32, u32, u32),
    /// Diagonal of leaf variable `z`.
    Zdiag(u32, u32),
    /// The `i`-th entry of the leaf variables' rows (`zr`).
    Zr(u32, u32),
    /// Diagonal of leaf row `r`.
    Rdiag(u32, u32),
    /// Entry `(r, a)` of `K_rv`.
    Rv(u32, u32, u32),
    /// The defining row `i`'s entry on its state.
    E(u32, u32),
    /// The defining row `i`'s diagonal.
    Ddiag(u32, u32),
    /// Entry `(i, b)` of `C_k` (`b` indexes `V_{k-1}`).
    C(u32, u32, u32),
}

/// One stage: its nodes by class and its dense blocks (row-major).
#[derive(Debug, Clone, Default)]
struct Stage {
    /// `V_k`: the states `S_k` (`ns` of them, `v[i]` defined by `d[i]`), then the inputs.
    v: Vec<usize>,
    ns: usize,
    /// Row stride of the blocks with a row per node of `V_k` or of `V_k`'s columns:
    /// `|V_k|` rounded up to a whole number of [`LANES`] (the padding stays zero).
    ld: usize,
    /// Defining rows, in the order of their states.
    d: Vec<usize>,
    /// Leaf rows and leaf variables.
    r: Vec<usize>,
    z: Vec<usize>,
    /// `(z, r)` local indices of each leaf-variable entry, grouped by `z`
    /// (`z_start[z]..z_start[z + 1]`), and their values.
    zr: Vec<(usize, usize)>,
    z_start: Vec<usize>,
    zr_val: Vec<f64>,
    zdiag: Vec<f64>,
    /// `|V| x |V|`: `P_k` (gathered, plus the next stage's cost-to-go).
    p: Vec<f64>,
    /// `|R| x |R|`: the leaf rows' block after the leaf variables, then its `L D L'`
    /// (unit `L` below the diagonal, `D` on it).
    rr: Vec<f64>,
    /// `|R| x |V|`: `K_rv`, and `G = R^-1 K_rv`.
    rv: Vec<f64>,
    g: Vec<f64>,
    /// `|U| x |U|`: `L D L'` of `P_uu`; `|U| x |S|`: `W = P_uu^-1 P_us`.
    uu: Vec<f64>,
    w: Vec<f64>,
    /// `|S| x lds`: `P'_k`, symmetrised, rows padded to `lds` (`|S|` rounded up to
    /// whole vectors).
    ps: Vec<f64>,
    lds: usize,
    /// `|V_{k-1}| x lds`: `C~_k'`.
    ct: Vec<f64>,
    /// The defining rows' entries on their states and their diagonals.
    e: Vec<f64>,
    ddiag: Vec<f64>,
    /// `|S| x |V_{k-1}|`: `C_k`, then `C~_k = E^-1 C_k`.
    c: Vec<f64>,
    /// `|S| x |V_{k-1}|`: `P'_k C~_k`.
    t: Vec<f64>,
    /// Work vectors of the solve (`|S|` or `|R|`, `|U|`), and the stage's `V` part of
    /// the solve's vector (padded to `ld`).
    q: Vec<f64>,
    q2: Vec<f64>,
    wv: Vec<f64>,
    xv: Vec<f64>,
}

/// The Riccati recursion over the stages of an OCP-shaped KKT matrix (module docs).
#[derive(Debug)]
pub(crate) struct RiccatiLdlt {
    dim: usize,
    stages: Vec<Stage>,
    gather: Vec<Dest>,
    fallback: Ldlt,
    /// Whether the last factorisation was the fallback's.
    on_fallback: bool,
    fallbacks: usize,
}

impl RiccatiLdlt {
    /// Factorisations handed to the sparse backend so far.
    pub fn fallbacks(&self) -> usize {
        self.fallbacks
    }

    /// Number of stages.
    #[cfg(test)]
    pub fn num_stages(&self) -> usize {
        self.stages.len()
    }

    fn analyse_stages(p: &KktPattern<'_>, stage: &[usize]) -> Result<Self, SolverError> {
        let dim = p.dim;
        let fail = |what: String| Err(SolverError::SymbolicFactorization(what));
        if stage.len() != dim {
            return fail(format!(
                "stage structure of {} nodes for a KKT matrix of dimension {dim}",
                stage.len()
            ));
        }
        let mut ids = stage.to_vec();
        ids.sort_unstable();
        ids.dedup();
        let ns = ids.len();
        let st: Vec<usize> = stage
            .iter()
            .map(|s| ids.binary_search(s).unwrap_or(0))
            .collect();
        let is_var = |i: usize| i < p.n_primal;
        // symmetric adjacency (off-diagonal)
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); dim];
        for c in 0..dim {
            for &r in &p.row_idx[p.col_ptr[c]..p.col_ptr[c + 1]] {
                if r != c {
                    adj[r].push(c);
                    adj[c].push(r);
                }
            }
        }
        let mut nodes: Vec<Vec<usize>> = vec![Vec::new(); ns];
        for i in 0..dim {
            nodes[st[i]].push(i);
        }
        // classes: 0 state, 1 input, 2 leaf variable, 3 leaf row, 4 defining row
        const STATE: u8 = 0;
        const INPUT: u8 = 1;
        const LEAF_VAR: u8 = 2;
        const LEAF_ROW: u8 = 3;
        const DEF_ROW: u8 = 4;
        let mut class = vec![u8::MAX; dim];
        let mut local = vec![NONE; dim];
        let mut stages: Vec<Stage> = vec![Stage::default(); ns];
        for k in 0..ns {
            let prev_adjacent = k > 0 && ids[k] - ids[k - 1] == 1;
            let mut states = Vec::new();
            let mut def = Vec::new();
            // A row with one neighbour in the stage, a variable, defines it: first the rows
            // that also touch the previous stage (the dynamics), then those with no other
            // neighbour (an initial row, or a dynamics row whose previous-stage entries
            // are all fixed variables), each for a variable not defined yet; every other
            // row is a leaf row.
            for pass in 0..2 {
                for &i in &nodes[k] {
                    if is_var(i) || class[i] != u8::MAX {
                        continue;
                    }
                    let mut own = adj[i].iter().copied().filter(|&j| st[j] == k);
                    let (first, second) = (own.next(), own.next());
                    let Some(target) = first.filter(|&j| second.is_none() && is_var(j)) else {
                        continue;
                    };
                    let earlier = adj[i].len() > 1;
                    if (pass == 0) != earlier {
                        continue;
                    }
                    for &j in &adj[i] {
                        if j != target && !(st[j] + 1 == k && prev_adjacent && is_var(j)) {
                            return fail(format!(
                                "KKT row node {i} (stage {}) defines node {target} and \
                                 touches node {j} of stage {}",
                                ids[k], stage[j]
                            ));
                        }
                    }
                    if class[target] == STATE {
                        if earlier {
                            return fail(format!(
                                "node {target} of stage {} is defined by two rows",
                                ids[k]
                            ));
                        }
                        continue;
                    }
                    class[target] = STATE;
                    class[i] = DEF_ROW;
                    states.push(target);
                    def.push(i);
                }
            }
            for &i in &nodes[k] {
                if is_var(i) || class[i] != u8::MAX {
                    continue;
                }
                if adj[i].iter().any(|&j| st[j] != k || !is_var(j)) {
                    return fail(format!(
                        "KKT row node {i} of stage {} touches another stage without \
                         defining a state",
                        ids[k]
                    ));
                }
                class[i] = LEAF_ROW;
            }
            let mut inputs = Vec::new();
            let mut leaf_vars = Vec::new();
            for &i in &nodes[k] {
                if !is_var(i) || class[i] == STATE {
                    continue;
                }
                if adj[i].iter().all(|&j| class[j] == LEAF_ROW && st[j] == k) {
                    class[i] = LEAF_VAR;
                    leaf_vars.push(i);
                } else {
                    class[i] = INPUT;
                    inputs.push(i);
                }
            }
            let s = &mut stages[k];
            s.ns = states.len();
            s.v = states;
            s.v.extend(inputs);
            s.d = def;
            s.z = leaf_vars;
            s.r = nodes[k]
                .iter()
                .copied()
                .filter(|&i| class[i] == LEAF_ROW)
                .collect();
            for (a, &i) in s.v.iter().enumerate() {
                local[i] = a;
            }
            for (a, &i) in s.d.iter().enumerate() {
                local[i] = a;
            }
            for (a, &i) in s.r.iter().enumerate() {
                local[i] = a;
            }
            for (a, &i) in s.z.iter().enumerate() {
                local[i] = a;
            }
        }
        // V_k may touch V_k, R_k and D_{k+1} only
        for i in 0..dim {
            if class[i] == STATE || class[i] == INPUT {
                for &j in &adj[i] {
                    let ok = (st[j] == st[i]
                        && matches!(class[j], STATE | INPUT | LEAF_ROW | DEF_ROW))
                        || (st[j] == st[i] + 1 && class[j] == DEF_ROW);
                    if !ok {
                        return fail(format!(
                            "KKT entry ({i}, {j}) does not fit the stage recursion"
                        ));
                    }
                }
            }
        }
        // the slots' destinations
        let mut gather = Vec::with_capacity(p.row_idx.len());
        let u = |x: usize| x as u32;
        for c in 0..dim {
            for &r in &p.row_idx[p.col_ptr[c]..p.col_ptr[c + 1]] {
                let (ci, ri) = (class[c], class[r]);
                let k = st[r].max(st[c]);
                let dest = if r == c {
                    match ci {
                        STATE | INPUT => Dest::P(u(k), u(local[c]), u(local[c])),
                        LEAF_VAR => Dest::Zdiag(u(k), u(local[c])),
                        LEAF_ROW => Dest::Rdiag(u(k), u(local[c])),
                        _ => Dest::Ddiag(u(k), u(local[c])),
                    }
                } else {
                    // order the pair as (row-ish, variable-ish)
                    let (a, b) = if matches!(ri, LEAF_ROW | DEF_ROW) {
                        (r, c)
                    } else {
                        (c, r)
                    };
                    let (ca, cb) = (class[a], class[b]);
                    match (ca, cb) {
                        (STATE | INPUT, STATE | INPUT) => Dest::P(u(k), u(local[a]), u(local[b])),
                        (LEAF_ROW, LEAF_VAR) => {
                            let s = &mut stages[k];
                            s.zr.push((local[b], local[a]));
                            // the index is fixed after sorting, below
                            Dest::Zr(u(k), u(s.zr.len() - 1))
                        }
                        (LEAF_ROW, STATE | INPUT) => Dest::Rv(u(k), u(local[a]), u(local[b])),
                        (DEF_ROW, STATE | INPUT) if st[b] == st[a] => {
                            if local[b] != local[a] {
                                return fail(format!(
                                    "defining row node {a} touches state node {b} of its \
                                     own stage"
                                ));
                            }
                            Dest::E(u(k), u(local[a]))
                        }
                        (DEF_ROW, STATE | INPUT) => Dest::C(u(k), u(local[a]), u(local[b])),
                        _ => {
                            return fail(format!(
                                "KKT entry ({r}, {c}) does not fit the stage recursion"
                            ));
                        }
                    }
                };
                gather.push(dest);
            }
        }
        // group the leaf-variable entries by variable
        for (k, s) in stages.iter_mut().enumerate() {
            let mut order: Vec<usize> = (0..s.zr.len()).collect();
            order.sort_by_key(|&i| s.zr[i]);
            let mut new_index = vec![0usize; s.zr.len()];
            for (to, &from) in order.iter().enumerate() {
                new_index[from] = to;
            }
            let sorted: Vec<(usize, usize)> = order.iter().map(|&i| s.zr[i]).collect();
            s.zr = sorted;
            for dest in gather.iter_mut() {
                if let Dest::Zr(kk, i) = dest
                    && *kk as usize == k
                {
                    *i = new_index[*i as usize] as u32;
                }
            }
            s.z_start = vec![0; s.z.len() + 1];
            for &(z, _) in &s.zr {
                s.z_start[z + 1] += 1;
            }
            for z in 0..s.z.len() {
                s.z_start[z + 1] += s.z_start[z];
            }
        }
        for s in stages.iter_mut() {
            s.ld = s.v.len().div_ceil(LANES) * LANES;
        }
        let nprev: Vec<usize> = (0..ns)
            .map(|k| if k > 0 { stages[k - 1].ld } else { 0 })
            .collect();
        for (k, s) in stages.iter_mut().enumerate() {
            let (nv, nsx, nr) = (s.v.len(), s.ns, s.r.len());
            let nu = nv - nsx;
            s.zr_val = vec![0.0; s.zr.len()];
            s.zdiag = vec![0.0; s.z.len()];
            let ld = s.ld;
            s.p = vec![0.0; nv * ld];
            s.rr = vec![0.0; nr * nr];
            s.rv = vec![0.0; nr * ld];
            s.g = vec![0.0; nr * ld];
            s.uu = vec![0.0; nu * nu];
            s.w = vec![0.0; nu * nsx];
            s.lds = nsx.div_ceil(LANES) * LANES;
            s.ps = vec![0.0; nsx * s.lds];
            s.ct = vec![0.0; nprev[k] * s.lds];
            s.e = vec![0.0; nsx];
            s.ddiag = vec![0.0; nsx];
            s.c = vec![0.0; nsx * nprev[k]];
            s.t = vec![0.0; nsx * nprev[k]];
            s.q = vec![0.0; s.lds.max(nr)];
            s.q2 = vec![0.0; s.lds];
            s.wv = vec![0.0; nv];
            s.xv = vec![0.0; ld];
        }
        let fallback = Ldlt::analyse(p)?;
        Ok(Self {
            dim,
            stages,
            gather,
            fallback,
            on_fallback: false,
            fallbacks: 0,
        })
    }

    /// Scatters `values` into the stage blocks.
    fn scatter(&mut self, values: &[f64]) {
        for s in &mut self.stages {
            s.p.fill(0.0);
            s.rr.fill(0.0);
            s.rv.fill(0.0);
        }
        for (&dest, &v) in self.gather.iter().zip(values) {
            match dest {
                Dest::P(k, a, b) => {
                    let s = &mut self.stages[k as usize];
                    let ld = s.ld;
                    let (a, b) = (a as usize, b as usize);
                    s.p[a * ld + b] = v;
                    s.p[b * ld + a] = v;
                }
                Dest::Zdiag(k, z) => self.stages[k as usize].zdiag[z as usize] = v,
                Dest::Zr(k, i) => self.stages[k as usize].zr_val[i as usize] = v,
                Dest::Rdiag(k, r) => {
                    let s = &mut self.stages[k as usize];
                    let nr = s.r.len();
                    s.rr[r as usize * (nr + 1)] = v;
                }
                Dest::Rv(k, r, a) => {
                    let s = &mut self.stages[k as usize];
                    s.rv[r as usize * s.ld + a as usize] = v;
                }
                Dest::E(k, i) => self.stages[k as usize].e[i as usize] = v,
                Dest::Ddiag(k, i) => self.stages[k as usize].ddiag[i as usize] = v,
                Dest::C(k, i, b) => {
                    let (head, tail) = self.stages.split_at_mut(k as usize);
                    let nprev = head[k as usize - 1].ld;
                    let s = &mut tail[0];
                    s.c[i as usize * nprev + b as usize] = v;
                    s.ct[b as usize * s.lds + i as usize] = v;
                }
            }
        }
    }

    /// The recursion on the scattered blocks; `None` when it must fall back.
    #[inline(always)]
    fn recursion<S: Simd>(&mut self, simd: S) -> Option<Inertia> {
        let mut inertia = Inertia::default();
        for k in (0..self.stages.len()).rev() {
            let (head, tail) = self.stages.split_at_mut(k);
            let s = &mut tail[0];
            let (nv, nsx, nr, ld) = (s.v.len(), s.ns, s.r.len(), s.ld);
            let nu = nv - nsx;
            // leaf variables: R -= K_rz K_zr / d_z
            for z in 0..s.z.len() {
                let d = s.zdiag[z];
                if !inertia.count_single(d) || !d.is_finite() {
                    return None;
                }
                let (a, b) = (s.z_start[z], s.z_start[z + 1]);
                for i in a..b {
                    let (ri, vi) = (s.zr[i].1, s.zr_val[i]);
                    for j in a..b {
                        let (rj, vj) = (s.zr[j].1, s.zr_val[j]);
                        s.rr[ri * nr + rj] -= vi * vj / d;
                    }
                }
            }
            // leaf rows: L D L' of R, G = R^-1 K_rv, P -= K_rv' G
            if nr > 0 {
                if !ldl_in_place(&mut s.rr, nr, &mut inertia) {
                    return None;
                }
                s.g.copy_from_slice(&s.rv);
                ldl_solve_rows(simd, &s.rr, nr, &mut s.g, ld);
                // P_a -= sum_r (K_rv)_ra G_r
                for (a, p_a) in s.p.chunks_exact_mut(ld).enumerate() {
                    for (q, rv_r) in s.q[..nr].iter_mut().zip(s.rv.chunks_exact(ld)) {
                        *q = -rv_r[a];
                    }
                    accumulate(simd, p_a, &s.q[..nr], &s.g, ld);
                }
            }
            // inputs: P_uu = L D L', W = P_uu^-1 P_us, P' = P_ss - P_su W
            if nu > 0 {
                for i in 0..nu {
                    for j in 0..nu {
                        s.uu[i * nu + j] = s.p[(nsx + i) * ld + nsx + j];
                    }
                    for j in 0..nsx {
                        s.w[i * nsx + j] = s.p[(nsx + i) * ld + j];
                    }
                }
                if !ldl_in_place(&mut s.uu, nu, &mut inertia) {
                    return None;
                }
                ldl_solve_rows(pulp::Scalar::new(), &s.uu, nu, &mut s.w, nsx);
            }
            if nsx == 0 {
                continue;
            }
            let lds = s.lds;
            for (p_i, ps_i) in s.p.chunks_exact(ld).zip(s.ps.chunks_exact_mut(lds)) {
                let ps_i = &mut ps_i[..nsx];
                ps_i.copy_from_slice(&p_i[..nsx]);
                for (&f, w_l) in p_i[nsx..nv].iter().zip(s.w.chunks_exact(nsx)) {
                    if f != 0.0 {
                        axpy(pulp::Scalar::new(), ps_i, -f, w_l);
                    }
                }
            }
            // symmetric to the bit (the lower triangle mirrored), so that the solve may
            // take P' by rows
            for i in 1..nsx {
                let (head, tail) = s.ps.split_at_mut(i * lds);
                for (j, &v) in tail[..i].iter().enumerate() {
                    head[j * lds + i] = v;
                }
            }
            if s.ps.iter().any(|v| !v.is_finite()) {
                return None;
            }
            // states and their defining rows: inertia (|S|, |S|), C~' P' C~ to P_{k-1}
            for i in 0..nsx {
                if s.ddiag[i] != 0.0 || s.e[i] == 0.0 {
                    return None;
                }
            }
            inertia.positive += nsx;
            inertia.negative += nsx;
            if k > 0 {
                let prev = &mut head[k - 1];
                let (np, ldp) = (prev.v.len(), prev.ld);
                if np == 0 {
                    continue;
                }
                for (c_i, &e) in s.c.chunks_exact_mut(ldp).zip(&s.e) {
                    let inv = 1.0 / e;
                    for v in c_i.iter_mut() {
                        *v *= inv;
                    }
                }
                // C~' by rows: the scattered C' with column i divided by e_i
                for i in 0..nsx {
                    s.q2[i] = 1.0 / s.e[i];
                }
                for ct_b in s.ct.chunks_exact_mut(lds) {
                    for (v, &inv) in ct_b[..nsx].iter_mut().zip(&s.q2[..nsx]) {
                        *v *= inv;
                    }
                }
                // T = P' C~, then P_{k-1} += C~' T, row by row
                for (ps_i, t_i) in s.ps.chunks_exact(lds).zip(s.t.chunks_exact_mut(ldp)) {
                    t_i.fill(0.0);
                    accumulate(simd, t_i, &ps_i[..nsx], &s.c, ldp);
                }

                for (a, p_a) in prev.p.chunks_exact_mut(ldp).enumerate().take(np) {
                    for (q, c_i) in s.q[..nsx].iter_mut().zip(s.c.chunks_exact(ldp)) {
                        *q = c_i[a];
                    }
                    accumulate(simd, p_a, &s.q[..nsx], &s.t, ldp);
                }
            }
        }
        Some(inertia)
    }
}

impl RiccatiLdlt {
    /// `rhs <- K^-1 rhs` with the recursion's factor: the forward sweep from the last
    /// stage to the first (each block's `B^-1 b_B`, its coupling's update), then the
    /// backward sweep from the first to the last (`x_B = B^-1 (b_B - F x_rest)`), on
    /// each stage's contiguous `V` part of the vector.
    #[inline(always)]
    fn solve_kernel<S: Simd>(&mut self, simd: S, rhs: &mut [f64]) {
        debug_assert_eq!(rhs.len(), self.dim);
        let nst = self.stages.len();
        for s in &mut self.stages {
            for (x, &va) in s.xv.iter_mut().zip(&s.v) {
                *x = rhs[va];
            }
        }
        for k in (0..nst).rev() {
            let (head, tail) = self.stages.split_at_mut(k);
            let s = &mut tail[0];
            let (nv, nsx, nr, ld) = (s.v.len(), s.ns, s.r.len(), s.ld);
            let nu = nv - nsx;
            // leaf variables: b_r -= K_rz b_z / d_z
            for z in 0..s.z.len() {
                let bz = rhs[s.z[z]] / s.zdiag[z];
                for i in s.z_start[z]..s.z_start[z + 1] {
                    rhs[s.r[s.zr[i].1]] -= s.zr_val[i] * bz;
                }
            }
            // leaf rows: t_R = R^-1 b_R, b_V -= K_rv' t_R
            if nr > 0 {
                let q = &mut s.q[..nr];
                for (qr, &r) in q.iter_mut().zip(&s.r) {
                    *qr = rhs[r];
                }
                ldl_solve_rows(pulp::Scalar::new(), &s.rr, nr, q, 1);
                for (rv_r, &t) in s.rv.chunks_exact(ld).zip(q.iter()) {
                    if t != 0.0 {
                        axpy(simd, &mut s.xv, -t, rv_r);
                    }
                }
                for (qr, &r) in q.iter().zip(&s.r) {
                    rhs[r] = *qr;
                }
            }
            // inputs: t_U = P_uu^-1 b_U, b_S -= P_su t_U
            if nu > 0 {
                let tu = &mut s.wv[..nu];
                tu.copy_from_slice(&s.xv[nsx..nv]);
                ldl_solve_rows(pulp::Scalar::new(), &s.uu, nu, tu, 1);
                for (i, x) in s.xv[..nsx].iter_mut().enumerate() {
                    let p_i = &s.p[i * ld + nsx..i * ld + nv];
                    let mut acc = 0.0;
                    for (&pl, &t) in p_i.iter().zip(tu.iter()) {
                        acc += pl * t;
                    }
                    *x -= acc;
                }
                s.xv[nsx..nv].copy_from_slice(tu);
            }
            if nsx == 0 {
                continue;
            }
            // t_S = E^-1 b_D, q = b_S - P' t_S, t_D = q / E, b_prev -= C~' q
            let lds = s.lds;
            let (ts, q) = (&mut s.q2[..lds], &mut s.q[..lds]);
            for (i, t) in ts[..nsx].iter_mut().enumerate() {
                *t = rhs[s.d[i]] / s.e[i];
            }
            q.fill(0.0);
            accumulate(simd, q, &ts[..nsx], &s.ps, lds);
            for i in 0..nsx {
                let qi = s.xv[i] - q[i];
                q[i] = qi;
                s.xv[i] = ts[i];
                rhs[s.d[i]] = qi / s.e[i];
            }
            let q = &s.q[..nsx];
            if k > 0 {
                let prev = &mut head[k - 1];
                let ldp = prev.ld;
                if ldp > 0 {
                    for (c_i, &qi) in s.c.chunks_exact(ldp).zip(q.iter()) {
                        if qi != 0.0 {
                            axpy(simd, &mut prev.xv, -qi, c_i);
                        }
                    }
                }
            }
        }
        for k in 0..nst {
            let (head, tail) = self.stages.split_at_mut(k);
            let s = &mut tail[0];
            let (nv, nsx, nr, ld) = (s.v.len(), s.ns, s.r.len(), s.ld);
            let nu = nv - nsx;
            if k > 0 && nsx > 0 {
                let prev = &head[k - 1];
                // w = C~ x_prev; x_S = t_S - w; x_D = t_D + E^-1 P' w
                let (lds, np) = (s.lds, prev.v.len());
                let (w, pw) = (&mut s.q[..lds], &mut s.q2[..lds]);
                w.fill(0.0);
                accumulate(simd, w, &prev.xv[..np], &s.ct, lds);
                pw.fill(0.0);
                accumulate(simd, pw, &w[..nsx], &s.ps, lds);
                for i in 0..nsx {
                    s.xv[i] -= w[i];
                    rhs[s.d[i]] += pw[i] / s.e[i];
                }
            }
            // x_U = t_U - W x_S
            for l in 0..nu {
                let mut acc = 0.0;
                for (&w, &x) in s.w[l * nsx..(l + 1) * nsx].iter().zip(&s.xv[..nsx]) {
                    acc += w * x;
                }
                s.xv[nsx + l] -= acc;
            }
            // x_R = t_R - G x_V
            for r in 0..nr {
                let mut acc = 0.0;
                for (&g, &x) in s.g[r * ld..r * ld + nv].iter().zip(&s.xv) {
                    acc += g * x;
                }
                rhs[s.r[r]] -= acc;
            }
            // x_z = (b_z - K_zr x_r) / d_z
            for z in 0..s.z.len() {
                let mut acc = rhs[s.z[z]];
                for i in s.z_start[z]..s.z_start[z + 1] {
                    acc -= s.zr_val[i] * rhs[s.r[s.zr[i].1]];
                }
                rhs[s.z[z]] = acc / s.zdiag[z];
            }
        }
        for s in &self.stages {
            for (&x, &va) in s.xv.iter().zip(&s.v) {
                rhs[va] = x;
            }
        }
    }
}

/// [`RiccatiLdlt::solve_kernel`] under `pulp`'s dispatch.
struct SolveOp<'a> {
    ric: &'a mut RiccatiLdlt,
    rhs: &'a mut [f64],
}

impl pulp::WithSimd for SolveOp<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        if !LANES.is_multiple_of(S::F64_LANES) {
            return self.ric.solve_kernel(pulp::Scalar::new(), self.rhs);
        }
        self.ric.solve_kernel(simd, self.rhs);
    }
}

/// Width of the vectors the padded rows are cut into (the `f64` lanes of the widest
/// vectors `pulp` dispatches to on x86-64 without AVX-512).
const LANES: usize = 4;

/// [`RiccatiLdlt::recursion`] under `pulp`'s dispatch.
struct RecursionOp<'a>(&'a mut RiccatiLdlt);

impl pulp::WithSimd for RecursionOp<'_> {
    type Output = Option<Inertia>;
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Option<Inertia> {
        // rows are padded to whole groups of LANES: wider vectors take the scalar path
        if !LANES.is_multiple_of(S::F64_LANES) {
            return self.0.recursion(pulp::Scalar::new());
        }
        self.0.recursion(simd)
    }
}

/// `y += a x` (`y` and `x` of one length), in vectors of `S` and the scalar tail: each
/// element `y + a x` with one multiplication and one addition, whatever the width.
#[inline(always)]
fn axpy<S: Simd>(simd: S, y: &mut [f64], a: f64, x: &[f64]) {
    let (yv, yt) = S::as_mut_simd_f64s(y);
    let (xv, xt) = S::as_simd_f64s(&x[..yv.len() * S::F64_LANES + yt.len()]);
    let av = simd.splat_f64s(a);
    for (yi, &xi) in yv.iter_mut().zip(xv) {
        *yi = simd.add_f64s(*yi, simd.mul_f64s(av, xi));
    }
    for (yi, &xi) in yt.iter_mut().zip(xt) {
        *yi += a * xi;
    }
}

/// `out += sum_j coeffs[j] rows[j]` (`rows[j] = rows[j ld..(j + 1) ld]`, `out` of
/// length `ld`), skipping zero coefficients: each element summed over `j` in order with
/// one multiplication and one addition per term, as [`axpy`] row by row, so every
/// vector width gives the same result. Up to four vectors of `out` stay in registers.
#[inline(always)]
fn accumulate<S: Simd>(simd: S, out: &mut [f64], coeffs: &[f64], rows: &[f64], ld: usize) {
    debug_assert_eq!(out.len(), ld);
    if ld.is_multiple_of(S::F64_LANES) {
        match ld / S::F64_LANES {
            1 => return accumulate_n::<S, 1>(simd, out, coeffs, rows, ld),
            2 => return accumulate_n::<S, 2>(simd, out, coeffs, rows, ld),
            3 => return accumulate_n::<S, 3>(simd, out, coeffs, rows, ld),
            4 => return accumulate_n::<S, 4>(simd, out, coeffs, rows, ld),
            _ => {}
        }
    }
    for (j, &f) in coeffs.iter().enumerate() {
        if f != 0.0 {
            axpy(simd, out, f, &rows[j * ld..(j + 1) * ld]);
        }
    }
}

/// [`accumulate`] with `out` in `N` vectors.
#[inline(always)]
fn accumulate_n<S: Simd, const N: usize>(
    simd: S,
    out: &mut [f64],
    coeffs: &[f64],
    rows: &[f64],
    ld: usize,
) {
    let (ov, _) = S::as_mut_simd_f64s(out);
    let mut acc: [S::f64s; N] = core::array::from_fn(|v| ov[v]);
    for (&f, row) in coeffs.iter().zip(rows.chunks_exact(ld)) {
        if f == 0.0 {
            continue;
        }
        let fv = simd.splat_f64s(f);
        let (rv, _) = S::as_simd_f64s(row);
        for v in 0..N {
            acc[v] = simd.add_f64s(acc[v], simd.mul_f64s(fv, rv[v]));
        }
    }
    ov[..N].copy_from_slice(&acc);
}

/// `L D L'` of the symmetric `n x n` row-major `a` in place (unit `L` below the
/// diagonal, `D` on it), without pivoting; counts the pivots' signs. False on a zero or
/// non-finite pivot.
fn ldl_in_place(a: &mut [f64], n: usize, inertia: &mut Inertia) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for l in 0..j {
            d -= a[j * n + l] * a[j * n + l] * a[l * n + l];
        }
        if !d.is_finite() || !inertia.count_single(d) {
            return false;
        }
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for l in 0..j {
                v -= a[i * n + l] * a[j * n + l] * a[l * n + l];
            }
            a[i * n + j] = v / d;
        }
    }
    true
}

/// `b <- A^-1 b` for the `n x m` row-major `b` (rows of `m`), with `A = L D L'` from
/// [`ldl_in_place`].
#[inline(always)]
fn ldl_solve_rows<S: Simd>(simd: S, f: &[f64], n: usize, b: &mut [f64], m: usize) {
    if m == 0 {
        return;
    }
    for i in 1..n {
        let (head, tail) = b.split_at_mut(i * m);
        let b_i = &mut tail[..m];
        for (l, b_l) in head.chunks_exact(m).enumerate() {
            let lil = f[i * n + l];
            if lil != 0.0 {
                axpy(simd, b_i, -lil, b_l);
            }
        }
    }
    for (i, b_i) in b.chunks_exact_mut(m).enumerate() {
        let d = f[i * n + i];
        for v in b_i.iter_mut() {
            *v /= d;
        }
    }
    for i in (0..n.saturating_sub(1)).rev() {
        let (head, tail) = b.split_at_mut((i + 1) * m);
        let b_i = &mut head[i * m..];
        for (l, b_l) in tail.chunks_exact(m).enumerate() {
            let lli = f[(i + 1 + l) * n + i];
            if lli != 0.0 {
                axpy(simd, b_i, -lli, b_l);
            }
        }
    }
}

impl LinearSolver for RiccatiLdlt {
    fn analyse(p: &KktPattern<'_>) -> Result<Self, SolverError> {
        match p.stage {
            Some(stage) => Self::analyse_stages(p, stage),
            None => Err(SolverError::SymbolicFactorization(
                "the Riccati backend needs the stage of every node".into(),
            )),
        }
    }

    fn factor(&mut self, values: &[f64]) -> FactorOutcome {
        self.scatter(values);
        if let Some(inertia) = pulp::Arch::new().dispatch(RecursionOp(self)) {
            self.on_fallback = false;
            return FactorOutcome::Ok(inertia);
        }
        self.on_fallback = true;
        self.fallbacks += 1;
        self.fallback.factor(values)
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        if self.on_fallback {
            self.fallback.solve_in_place(rhs);
            return;
        }
        pulp::Arch::new().dispatch(SolveOp { ric: self, rhs });
    }

    fn factor_nnz(&self) -> usize {
        self.stages
            .iter()
            .map(|s| {
                let (nv, nsx, nr) = (s.v.len(), s.ns, s.r.len());
                s.zr.len()
                    + s.z.len()
                    + nr * (nr + 1) / 2
                    + nr * nv
                    + nv * nv
                    + nsx * nsx
                    + s.c.len()
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nlp::kkt::KktMatrix;
    use crate::nlp::kkt::tests::{dense_inertia, dense_of, rng};
    use crate::nlp::linear_solver::Staged;

    /// The shape of a random OCP-like Newton matrix.
    #[derive(Debug, Clone, Copy)]
    struct Shape {
        stages: usize,
        nx: usize,
        nu: usize,
        /// Leaf rows per stage, each with a leaf variable of its own when `leaf_vars`.
        nr: usize,
        leaf_vars: bool,
    }

    /// The pattern of an OCP's Newton matrix (see [`pattern`]).
    struct Ocp {
        dim: usize,
        nf: usize,
        hess: Vec<(usize, usize)>,
        jac: Vec<(usize, usize)>,
        /// The stage of every node.
        stage: Vec<usize>,
        /// The defining rows with their states.
        defining: Vec<(usize, usize)>,
        /// Which rows are inequalities.
        ineq: Vec<bool>,
    }

    impl Ocp {
        /// A KKT matrix of the pattern on the Riccati backend.
        fn riccati(&self) -> Result<KktMatrix<RiccatiLdlt>, SolverError> {
            KktMatrix::new(
                self.dim,
                self.nf,
                &self.hess,
                &self.jac,
                &[],
                Some((&self.stage, Staged::Riccati)),
            )
        }

        /// Random values: Hessians of either sign (some diagonals zero before the shift
        /// of 4 that keeps the sparse backend, which does not pair here, away from zero
        /// pivots), leaf variables' diagonals alike, inequality rows `-D < 0`, defining
        /// rows 0 on the diagonal and a random entry on their state.
        fn fill(&self, kkt: &mut KktMatrix<impl LinearSolver>, st: &mut u64) {
            for v in kkt.values.iter_mut() {
                *v = rng(st);
            }
            for i in 0..self.nf {
                let r = rng(st);
                kkt.values[kkt.diag_slot[i]] = 4.0 + if r > 0.7 { 0.0 } else { 3.0 * r };
            }
            for (k, &is_ineq) in self.ineq.iter().enumerate() {
                kkt.values[kkt.diag_slot[self.nf + k]] =
                    if is_ineq { -0.1 * (1.5 + rng(st)) } else { 0.0 };
            }
        }
    }

    /// The pattern of an OCP's Newton matrix: per stage `nx` states, `nu` inputs (none
    /// at the last stage), `nr` leaf rows on all of the stage's states and inputs (and
    /// on a leaf variable each), and the `nx` rows defining the states (from the
    /// previous stage's states and inputs; an initial row at stage 0).
    fn pattern(sh: Shape) -> Ocp {
        let mut stage = Vec::new();
        let (mut x_of, mut u_of, mut z_of) = (Vec::new(), Vec::new(), Vec::new());
        for t in 0..sh.stages {
            let nu = if t + 1 < sh.stages { sh.nu } else { 0 };
            let nz = if sh.leaf_vars { sh.nr } else { 0 };
            x_of.push((stage.len()..stage.len() + sh.nx).collect::<Vec<_>>());
            stage.extend(std::iter::repeat_n(t, sh.nx));
            u_of.push((stage.len()..stage.len() + nu).collect::<Vec<_>>());
            stage.extend(std::iter::repeat_n(t, nu));
            z_of.push((stage.len()..stage.len() + nz).collect::<Vec<_>>());
            stage.extend(std::iter::repeat_n(t, nz));
        }
        let nf = stage.len();
        let mut hess = Vec::new();
        for t in 0..sh.stages {
            let v: Vec<usize> = x_of[t].iter().chain(&u_of[t]).copied().collect();
            for (a, &i) in v.iter().enumerate() {
                for &j in &v[..=a] {
                    hess.push((i, j));
                }
            }
            for &z in &z_of[t] {
                hess.push((z, z));
            }
        }
        let (mut jac, mut defining, mut ineq) = (Vec::new(), Vec::new(), Vec::new());
        let mut row = nf;
        for t in 0..sh.stages {
            for &x in &x_of[t] {
                jac.push((row, x));
                if t > 0 {
                    for &j in x_of[t - 1].iter().chain(&u_of[t - 1]) {
                        jac.push((row, j));
                    }
                }
                defining.push((row, x));
                ineq.push(false);
                stage.push(t);
                row += 1;
            }
            for i in 0..sh.nr {
                for &j in x_of[t].iter().chain(&u_of[t]) {
                    jac.push((row, j));
                }
                if sh.leaf_vars {
                    jac.push((row, z_of[t][i]));
                }
                ineq.push(true);
                stage.push(t);
                row += 1;
            }
        }
        Ocp {
            dim: row,
            nf,
            hess,
            jac,
            stage,
            defining,
            ineq,
        }
    }

    /// Random OCP-shaped matrices (1 to 4 stages, up to 3 states, inputs and leaf rows,
    /// with and without leaf variables): the recursion's inertia is the dense
    /// eigenvalues', and wherever the sparse backend solves to a backward error of
    /// 1e-12, the Riccati backend does too, with the same solution to rounding.
    #[test]
    fn riccati_and_sparse_backends_agree_on_inertia_and_solutions() {
        let mut st = 23u64;
        let (mut compared, mut recursions) = (0, 0);
        for stages in 1..5 {
            for nx in 1..4 {
                for nu in 0..3 {
                    for nr in 0..3 {
                        for (rep, leaf_vars) in [(0, true), (1, false), (2, true)] {
                            let sh = Shape {
                                stages,
                                nx,
                                nu,
                                nr,
                                leaf_vars,
                            };
                            let trial = format!("{sh:?} rep {rep}");
                            let ocp = pattern(sh);
                            let dim = ocp.dim;
                            let mut sparse: KktMatrix<Ldlt> =
                                KktMatrix::new(dim, ocp.nf, &ocp.hess, &ocp.jac, &[], None)
                                    .unwrap();
                            let ric = ocp.riccati();
                            let mut ric = ric.unwrap_or_else(|e| panic!("{trial}: {e}"));
                            assert_eq!(ric.backend().num_stages(), stages);
                            ocp.fill(&mut sparse, &mut st);
                            ric.values.copy_from_slice(&sparse.values);
                            let before = ric.backend().fallbacks();
                            let fr = ric.factor();
                            if ric.backend().fallbacks() == before {
                                recursions += 1;
                            }
                            let FactorOutcome::Ok(ir) = fr else {
                                panic!("{trial}: {fr:?}");
                            };
                            assert_eq!(ir, dense_inertia(&ric), "{trial}: inertia");
                            let FactorOutcome::Ok(is) = sparse.factor() else {
                                continue;
                            };
                            assert_eq!(ir, is, "{trial}: inertia against sparse");
                            let rhs: Vec<f64> = (0..dim).map(|_| rng(&mut st)).collect();
                            let (mut xa, mut xb) = (vec![0.0; dim], vec![0.0; dim]);
                            if sparse.solve_refined(&rhs, &mut xa, 10, 1e-15) > 1e-12 {
                                continue;
                            }
                            let rb = ric.solve_refined(&rhs, &mut xb, 10, 1e-15);
                            assert!(rb < 1e-12, "{trial}: backward error {rb}");
                            let scale = xa.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                            if scale > 1e6 {
                                // too ill-conditioned for two backward-stable solutions
                                // to agree to 1e-8
                                continue;
                            }
                            for i in 0..dim {
                                assert!(
                                    (xa[i] - xb[i]).abs() <= 1e-8 * scale,
                                    "{trial} row {i}: {} vs {}",
                                    xa[i],
                                    xb[i]
                                );
                            }
                            compared += 1;
                        }
                    }
                }
            }
        }
        eprintln!("{compared} compared, {recursions} by the recursion");
        assert!(compared > 300, "{compared} compared");
        assert!(recursions > 300, "{recursions} by the recursion");
    }

    /// Without a refinement step, the recursion's own solve (no fallback) meets the
    /// dense matrix to rounding: the recursion is an exact factorisation, not a
    /// preconditioner that refinement rescues.
    #[test]
    fn one_solve_of_the_recursion_is_exact() {
        let mut st = 5u64;
        let sh = Shape {
            stages: 4,
            nx: 3,
            nu: 2,
            nr: 2,
            leaf_vars: true,
        };
        let ocp = pattern(sh);
        let dim = ocp.dim;
        let mut ric = ocp.riccati().unwrap();
        for trial in 0..20 {
            ocp.fill(&mut ric, &mut st);
            assert!(matches!(ric.factor(), FactorOutcome::Ok(_)), "{trial}");
            assert_eq!(ric.backend().fallbacks(), 0, "{trial}");
            let dense = dense_of(&ric);
            let b: Vec<f64> = (0..dim).map(|_| rng(&mut st)).collect();
            let mut x = b.clone();
            ric.backend_mut().solve_in_place(&mut x);
            let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for i in 0..dim {
                let r: f64 = (0..dim).map(|j| dense[i * dim + j] * x[j]).sum::<f64>() - b[i];
                assert!(r.abs() < 1e-11 * scale * 10.0, "trial {trial} row {i}: {r}");
            }
        }
    }

    /// A regularised equality row (`-delta_c` on a defining row's diagonal) and a zero
    /// input pivot are handed to the sparse fallback, which gives the dense inertia and
    /// solves; the next regular factorisation is the recursion's again.
    #[test]
    fn regularised_rows_and_zero_pivots_fall_back_to_the_sparse_backend() {
        let mut st = 9u64;
        let sh = Shape {
            stages: 3,
            nx: 2,
            nu: 1,
            nr: 1,
            leaf_vars: true,
        };
        let ocp = pattern(sh);
        let (nf, stage) = (ocp.nf, &ocp.stage);
        let mut ric = ocp.riccati().unwrap();
        ocp.fill(&mut ric, &mut st);
        let base = ric.values.clone();
        let check = |ric: &mut KktMatrix<RiccatiLdlt>, what: &str| {
            let FactorOutcome::Ok(inertia) = ric.factor() else {
                panic!("{what}: not factorised");
            };
            assert_eq!(inertia, dense_inertia(ric), "{what}");
            let b: Vec<f64> = (0..ric.dim).map(|i| (i as f64).sin()).collect();
            let mut x = vec![0.0; ric.dim];
            let rel = ric.solve_refined(&b, &mut x, 5, 1e-15);
            assert!(rel < 1e-12, "{what}: backward error {rel}");
        };
        check(&mut ric, "regular");
        assert_eq!(ric.backend().fallbacks(), 0);
        // -delta_c on every defining row
        for &(r, _) in &ocp.defining {
            ric.values[ric.diag_slot[r]] = -1e-8;
        }
        check(&mut ric, "delta_c");
        assert_eq!(ric.backend().fallbacks(), 1);
        ric.values.copy_from_slice(&base);
        check(&mut ric, "regular again");
        assert_eq!(ric.backend().fallbacks(), 1);
        // an input with no entry at all: a zero pivot of the recursion, and the matrix
        // singular, which the fallback reports
        let u = (0..nf).find(|&j| stage[j] == 0 && j >= sh.nx).unwrap();
        for c in 0..ric.dim {
            for p in ric.col_ptr[c]..ric.col_ptr[c + 1] {
                if ric.row_idx[p] == u || c == u {
                    ric.values[p] = 0.0;
                }
            }
        }
        assert_eq!(ric.factor(), FactorOutcome::Singular);
        assert_eq!(ric.backend().fallbacks(), 2);
    }

    /// The vector kernels (whatever width `pulp` dispatches to) and the scalar ones give
    /// the same factor and the same solution bit for bit.
    #[test]
    fn vector_and_scalar_kernels_agree_bit_for_bit() {
        let mut st = 31u64;
        let sh = Shape {
            stages: 5,
            nx: 3,
            nu: 2,
            nr: 3,
            leaf_vars: true,
        };
        let ocp = pattern(sh);
        let dim = ocp.dim;
        let (mut a, mut b) = (ocp.riccati().unwrap(), ocp.riccati().unwrap());
        for trial in 0..10 {
            ocp.fill(&mut a, &mut st);
            b.values.copy_from_slice(&a.values);
            let values = a.values.clone();
            let ra = a.backend_mut();
            let rb = b.backend_mut();
            ra.scatter(&values);
            rb.scatter(&values);
            let ia = pulp::Arch::new().dispatch(RecursionOp(ra));
            let ib = rb.recursion(pulp::Scalar::new());
            assert_eq!(ia, ib, "trial {trial}");
            assert!(ia.is_some(), "trial {trial}");
            for (sa, sb) in ra.stages.iter().zip(&rb.stages) {
                for (x, y) in [
                    (&sa.p, &sb.p),
                    (&sa.ps, &sb.ps),
                    (&sa.g, &sb.g),
                    (&sa.t, &sb.t),
                ] {
                    assert!(
                        x.iter()
                            .zip(y.iter())
                            .all(|(u, v)| u.to_bits() == v.to_bits()),
                        "trial {trial}: factors differ"
                    );
                }
            }
            ra.on_fallback = false;
            rb.on_fallback = false;
            let rhs: Vec<f64> = (0..dim).map(|_| rng(&mut st)).collect();
            let (mut xa, mut xb) = (rhs.clone(), rhs);
            ra.solve_in_place(&mut xa);
            rb.solve_kernel(pulp::Scalar::new(), &mut xb);
            assert!(
                xa.iter().zip(&xb).all(|(u, v)| u.to_bits() == v.to_bits()),
                "trial {trial}: solutions differ"
            );
        }
    }

    /// A defining row whose previous-stage entries are gone (the variables they were on
    /// fixed, as the first input of `Q(s, a)`) still defines its state, so the recursion
    /// takes the matrix without a fallback; the inertia is the dense one.
    #[test]
    fn a_defining_row_without_previous_stage_entries_still_defines_its_state() {
        let mut st = 13u64;
        let sh = Shape {
            stages: 3,
            nx: 2,
            nu: 1,
            nr: 2,
            leaf_vars: true,
        };
        let mut ocp = pattern(sh);
        // the first defining row of stage 1 loses its entries on stage 0
        let (row, state) = ocp
            .defining
            .iter()
            .copied()
            .find(|&(r, _)| ocp.stage[r] == 1)
            .unwrap();
        let stage = ocp.stage.clone();
        ocp.jac.retain(|&(r, c)| r != row || stage[c] == 1);
        assert!(ocp.jac.contains(&(row, state)));
        let mut ric = ocp.riccati().unwrap();
        assert_eq!(ric.backend().stages[1].ns, sh.nx);
        for trial in 0..5 {
            ocp.fill(&mut ric, &mut st);
            let FactorOutcome::Ok(inertia) = ric.factor() else {
                panic!("{trial}: not factorised");
            };
            assert_eq!(ric.backend().fallbacks(), 0, "{trial}");
            assert_eq!(inertia, dense_inertia(&ric), "{trial}");
        }
    }

    /// Structures the recursion does not take are refused by the analysis, naming the
    /// entry: a leaf row across stages, a state defined twice, Hessian entries between
    /// stages.
    #[test]
    fn structures_outside_the_recursion_are_refused() {
        let sh = Shape {
            stages: 3,
            nx: 2,
            nu: 1,
            nr: 1,
            leaf_vars: false,
        };
        let Ocp {
            dim,
            nf,
            hess,
            jac,
            stage,
            ..
        } = pattern(sh);
        let refused = |hess: &[(usize, usize)], jac: &[(usize, usize)], stage: &[usize]| {
            KktMatrix::<RiccatiLdlt>::new(dim, nf, hess, jac, &[], Some((stage, Staged::Riccati)))
                .map(|_| ())
                .unwrap_err()
                .to_string()
        };
        // a Hessian entry between a state of stage 1 and one of stage 2
        let mut h = hess.clone();
        let (x1, x2) = (
            (0..nf).find(|&j| stage[j] == 1).unwrap(),
            (0..nf).find(|&j| stage[j] == 2).unwrap(),
        );
        h.push((x2, x1));
        let e = refused(&h, &jac, &stage);
        assert!(e.contains("does not fit"), "{e}");
        // a leaf row of stage 2 on a state of stage 1
        let leaf = (nf..dim).rev().find(|&r| stage[r] == 2).unwrap();
        let mut j = jac.clone();
        j.push((leaf, x1));
        let e = refused(&hess, &j, &stage);
        assert!(e.contains("touches another stage"), "{e}");
        // no stages at all
        let e = KktMatrix::<RiccatiLdlt>::new(dim, nf, &hess, &jac, &[], None)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(e.contains("stage"), "{e}");
    }
}
