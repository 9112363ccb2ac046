//! Evaluations of the test problems do not allocate: checked with a counting global
//! allocator whose counter is per thread (tests run on parallel threads).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use rnmpc_ocp::nlp::Nlp;
use rnmpc_ocp::test_problems::{DenseAd, UnicycleTracking, hock_schittkowski, hs};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

/// Evaluates every callback once into preallocated buffers and returns the number of
/// allocations made during the evaluations.
fn count_evaluation_allocations(nlp: &mut dyn Nlp, x: &[f64]) -> usize {
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    let mut grad = vec![0.0; n];
    let mut g = vec![0.0; m];
    let mut jac = vec![0.0; nlp.jacobian_nnz()];
    let mut hess = vec![0.0; nlp.hessian_nnz()];
    let lambda = vec![0.5; m];
    let before = allocations();
    for _ in 0..3 {
        nlp.objective(x).unwrap();
        nlp.gradient(x, &mut grad).unwrap();
        nlp.constraints(x, &mut g).unwrap();
        nlp.jacobian_values(x, &mut jac).unwrap();
        nlp.hessian_values(x, 1.0, &lambda, &mut hess).unwrap();
    }
    allocations() - before
}

#[test]
fn the_counter_counts() {
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    drop(v);
    assert!(allocations() > before);
}

#[test]
fn dense_ad_evaluations_do_not_allocate() {
    let mut nlp = DenseAd::new(hs::Hs071);
    assert_eq!(
        count_evaluation_allocations(&mut nlp, &[1.0, 5.0, 5.0, 1.0]),
        0
    );
    for mut p in hock_schittkowski() {
        let mut x = vec![0.0; p.problem.num_variables()];
        p.problem.initial_point(&mut x);
        assert_eq!(
            count_evaluation_allocations(&mut *p.problem, &x),
            0,
            "{}",
            p.name
        );
    }
}

#[test]
fn unicycle_evaluations_do_not_allocate() {
    let mut nlp = UnicycleTracking::new(60);
    let mut x = vec![0.0; nlp.num_variables()];
    nlp.initial_point(&mut x);
    assert_eq!(count_evaluation_allocations(&mut nlp, &x), 0);
}
