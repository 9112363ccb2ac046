//! The sensitivity workspace on the robot's robust NMPC (`N = 15`): a reused workspace
//! gives exactly the one-off `compute`, does not allocate in a warm call, the gradient-only
//! call matches the full one, the solver's factorisation agrees with the independent
//! equilibrated LU of `kkt::OwnKkt` (the fallback), and the exact Hessian by the Schur
//! complement (no `dz*/dtheta`) agrees with the one assembled from `dz*/dtheta`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use rnmpc_ocp::nlp::{Settings, Solver};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::robot::{RobotOcp, robot_ocp, set_window};
use rnmpc_sens::{KktSource, SensitivityOptions, SensitivityResult, SensitivityWorkspace, compute};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The robot's robust OCP at the reference window starting at `k0`.
fn robot(k0: usize) -> RobotOcp {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, k0);
    ocp
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// The allocations of one `compute_into` call.
fn warm_allocations(
    workspace: &mut SensitivityWorkspace,
    solver: &mut Solver,
    ocp: &mut RobotOcp,
    options: SensitivityOptions,
    result: &mut SensitivityResult,
) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    workspace
        .compute_into(solver, ocp, options, result)
        .unwrap();
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn workspace_matches_compute_and_the_fallback() {
    let all = SensitivityOptions::default();
    let mut workspace = SensitivityWorkspace::new();
    let mut result = SensitivityResult::default();
    for k0 in [0, 16] {
        let mut ocp = robot(k0);
        let settings = Settings {
            tol: 1e-10,
            ..Settings::default()
        };
        let mut solver = Solver::new(&ocp, settings).unwrap();
        assert!(solver.solve(&mut ocp, None).unwrap().status.is_success());
        let one_off = compute(&mut solver, &mut ocp, all).unwrap();
        assert_eq!(one_off.kkt_source, KktSource::Solver);
        assert!(one_off.kkt_residual <= 1e-10, "{}", one_off.kkt_residual);
        workspace
            .compute_into(&mut solver, &mut ocp, all, &mut result)
            .unwrap();
        assert_eq!(result, one_off);
        // A warm call (same structure, buffers sized) allocates nothing.
        let allocated = warm_allocations(&mut workspace, &mut solver, &mut ocp, all, &mut result);
        assert_eq!(
            allocated, 0,
            "k0 {k0}: a warm call allocated {allocated} times"
        );
        // The gradient alone is the full call's gradient.
        let gradient = compute(&mut solver, &mut ocp, SensitivityOptions::GRADIENT).unwrap();
        assert!(max_rel(&gradient.gradient, &one_off.gradient) < 1e-14);
        assert!(gradient.exact_hessian.is_empty() && gradient.dx_dtheta.is_empty());
        // The independent LU of the fallback (its D_g comes from the constraint values,
        // not from the solver's slacks; measured agreement about 1e-13).
        let mut own = SensitivityWorkspace::new();
        own.set_kkt_source(KktSource::Equilibrated);
        let mut lu = SensitivityResult::default();
        own.compute_into(&mut solver, &mut ocp, all, &mut lu)
            .unwrap();
        assert_eq!(lu.kkt_source, KktSource::Equilibrated);
        let (dh, dg) = (
            max_rel(&lu.exact_hessian, &one_off.exact_hessian),
            max_rel(&lu.gradient, &one_off.gradient),
        );
        eprintln!("k0 {k0}: fallback vs solver: exact Hessian {dh:.1e}, gradient {dg:.1e}");
        assert!(dg == 0.0, "{dg}");
        assert!(dh < 1e-10, "{dh}");
        // The Hessian without dz*/dtheta (the Schur complement of the final system) at
        // the same solution: the one assembled from dz*/dtheta, to rounding, exactly
        // symmetric, and a warm call allocates nothing either.
        let hessian = SensitivityOptions::HESSIAN;
        let schur = compute(&mut solver, &mut ocp, hessian).unwrap();
        assert_eq!(schur.kkt_source, KktSource::Solver);
        assert!(schur.schur_complement);
        assert!(schur.kkt_residual <= 1e-10, "{}", schur.kkt_residual);
        assert!(schur.dx_dtheta.is_empty() && schur.dlambda_dtheta.is_empty());
        assert_eq!(schur.gradient, one_off.gradient);
        assert_eq!(schur.paper_hessian, one_off.paper_hessian);
        let ds = max_rel(&schur.exact_hessian, &one_off.exact_hessian);
        eprintln!("k0 {k0}: Schur complement vs dz*/dtheta: exact Hessian {ds:.1e}");
        assert!(ds < 1e-12, "{ds}");
        let p = schur.gradient.len();
        for a in 0..p {
            for b in 0..a {
                assert_eq!(
                    schur.exact_hessian[a * p + b],
                    schur.exact_hessian[b * p + a]
                );
            }
        }
        workspace
            .compute_into(&mut solver, &mut ocp, hessian, &mut result)
            .unwrap();
        let allocated =
            warm_allocations(&mut workspace, &mut solver, &mut ocp, hessian, &mut result);
        assert_eq!(
            allocated, 0,
            "k0 {k0}: a warm Hessian call allocated {allocated} times"
        );
        assert_eq!(result, schur);
    }
}
