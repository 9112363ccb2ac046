//! The final KKT system's solves after a warm solve perform no heap allocation
//! (counting global allocator): one column, and many columns once the buffers have the
//! width.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rnmpc_ocp::nlp::{Settings, Solver, Status, WarmStart};
use rnmpc_ocp::test_problems::hand_coded::Hs071;
use rnmpc_sens::FinalSystem;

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
fn final_kkt_solves_after_a_warm_solve_do_not_allocate() {
    let mut p = Hs071::default();
    let mut solver = Solver::new(&p, Settings::default()).unwrap();
    let mut system = FinalSystem::new();
    assert_eq!(solver.solve(&mut p, None).unwrap().status, Status::Solved);
    // the first use builds the structure
    let (mut rx, mut rg) = (vec![1.0; 4 * 12], vec![1.0; 2 * 12]);
    system
        .solve_columns(&mut solver, &mut rx, &mut rg, 12, 1e-14)
        .unwrap();
    let warm = WarmStart::from_solution(solver.solution());
    let mut settings = solver.settings().clone();
    settings.warm_start_init_point = true;
    settings.mu_init = 1e-6;
    solver.set_settings(settings).unwrap();
    p.eq_shift = 0.01;
    assert!(
        solver
            .solve(&mut p, Some(&warm))
            .unwrap()
            .status
            .is_success()
    );
    let mut rx1 = vec![1.0; 4];
    let mut rg1 = vec![1.0; 2];
    let (r, n_alloc) = count(|| system.solve(&mut solver, &mut rx1, &mut rg1));
    assert!(r.unwrap() < 1e-12);
    assert_eq!(n_alloc, 0, "the one-column solve allocated {n_alloc} times");
    // the equality moved by 0.01: the reused workspace solved the new system, as a
    // fresh one does (to rounding: its equilibration starts elsewhere)
    let (mut rx2, mut rg2) = (vec![1.0; 4], vec![1.0; 2]);
    FinalSystem::new()
        .solve(&mut solver, &mut rx2, &mut rg2)
        .unwrap();
    for (a, b) in rx1.iter().chain(&rg1).zip(rx2.iter().chain(&rg2)) {
        assert!((a - b).abs() <= 1e-10 * b.abs().max(1.0), "{a} vs {b}");
    }
    let (r, n_alloc) = count(|| system.solve_columns(&mut solver, &mut rx, &mut rg, 12, 1e-14));
    assert!(r.unwrap() < 1e-12);
    assert_eq!(n_alloc, 0, "the 12-column solve allocated {n_alloc} times");
    let (r, n_alloc) = count(|| system.factor(&mut solver));
    assert!(r.is_ok());
    assert_eq!(n_alloc, 0, "refactorising allocated {n_alloc} times");
}
