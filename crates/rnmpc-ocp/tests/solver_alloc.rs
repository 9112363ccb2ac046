//! A warm solve on a known structure performs no heap allocation (counting global
//! allocator), with `print_level = 0`.

mod solver_common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rnmpc_ocp::nlp::{LinearSolverKind, MuStrategy, Settings, Solver, Status, WarmStart};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::UnicycleTracking;
use rnmpc_ocp::test_problems::robot::{robot_ocp, set_window};
use solver_common::{Chain, Hs071};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    ALLOCS.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    let r = f();
    COUNTING.store(false, Ordering::SeqCst);
    (r, ALLOCS.load(Ordering::SeqCst))
}

// One test function only: the counter is global, parallel tests would pollute it.
#[test]
fn warm_solves_do_not_allocate() {
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        // HS071: cold solve, then a second cold solve and a warm-started solve
        let mut p = Hs071::default();
        let settings = Settings {
            mu_strategy: strategy,
            ..Settings::default()
        };
        let mut solver = Solver::new(&p, settings).unwrap();
        let first = solver.solve(&mut p, None).unwrap().status;
        assert_eq!(first, Status::Solved);
        let warm = WarmStart::from_solution(solver.solution());
        let (st, n_alloc) = count(|| solver.solve(&mut p, None).map(|s| s.status));
        assert_eq!(st.unwrap(), Status::Solved);
        assert_eq!(
            n_alloc, 0,
            "HS071 {strategy:?}: second solve allocated {n_alloc} times"
        );
        let mut ws_settings = solver.settings().clone();
        ws_settings.warm_start_init_point = true;
        ws_settings.mu_init = 1e-6;
        solver.set_settings(ws_settings).unwrap();
        p.eq_shift = 0.01;
        let (st, n_alloc) = count(|| solver.solve(&mut p, Some(&warm)).map(|s| s.status));
        assert!(st.unwrap().is_success());
        assert_eq!(
            n_alloc, 0,
            "HS071 {strategy:?}: warm start allocated {n_alloc} times"
        );
        // a banded chain with a fixed variable
        let mut c = Chain { n: 200, x0: 0.5 };
        let mut solver = Solver::new(
            &c,
            Settings {
                mu_strategy: strategy,
                ..Settings::default()
            },
        )
        .unwrap();
        assert!(solver.solve(&mut c, None).unwrap().status.is_success());
        c.x0 = 0.6;
        let (st, n_alloc) = count(|| solver.solve(&mut c, None).map(|s| s.status));
        assert!(st.unwrap().is_success());
        assert_eq!(
            n_alloc, 0,
            "chain {strategy:?}: second solve allocated {n_alloc} times"
        );

        // the scalable OCP of test_problems (a larger KKT)
        let mut o = UnicycleTracking::new(60);
        let mut solver = Solver::new(
            &o,
            Settings {
                mu_strategy: strategy,
                ..Settings::default()
            },
        )
        .unwrap();
        assert!(solver.solve(&mut o, None).unwrap().status.is_success());
        let (st, n_alloc) = count(|| solver.solve(&mut o, None).map(|s| s.status));
        assert!(st.unwrap().is_success());
        assert_eq!(
            n_alloc, 0,
            "OCP {strategy:?}: second solve allocated {n_alloc} times"
        );

        // the robot's robust NMPC on the backends over stages: the next window's solve
        for kind in [LinearSolverKind::Stagewise, LinearSolverKind::Riccati] {
            let mut r = robot_ocp(Scheme::Robust);
            set_window(&mut r, 0);
            let mut solver = Solver::new(
                &r,
                Settings {
                    mu_strategy: strategy,
                    linear_solver: kind,
                    ..Settings::default()
                },
            )
            .unwrap();
            assert_eq!(solver.linear_solver_in_use(), kind);
            assert!(solver.solve(&mut r, None).unwrap().status.is_success());
            set_window(&mut r, 1);
            let (st, n_alloc) = count(|| solver.solve(&mut r, None).map(|s| s.status));
            assert!(st.unwrap().is_success());
            assert_eq!(
                n_alloc, 0,
                "robot, {kind:?} {strategy:?}: second solve allocated {n_alloc} times"
            );
        }
    }
}
