//! Debug helper: prints the iteration log of one named problem (`SOLVER_DEBUG=name`, a
//! HS or outcome problem name or `Unicycle<N>`; `SOLVER_ADAPTIVE=1` for adaptive mu).
use rnmpc_ocp::nlp::{MuStrategy, Settings, Solver};
use rnmpc_ocp::test_problems::{hock_schittkowski, outcome::outcome_problems};

#[test]
fn debug_log() {
    let Ok(name) = std::env::var("SOLVER_DEBUG") else {
        return;
    };
    let adaptive = std::env::var("SOLVER_ADAPTIVE").is_ok();
    let mut probs: Vec<(String, Box<dyn rnmpc_ocp::nlp::Nlp + Send>)> = hock_schittkowski()
        .into_iter()
        .map(|p| (p.name.to_string(), p.problem))
        .collect();
    probs.extend(
        outcome_problems()
            .into_iter()
            .map(|p| (p.name.to_string(), p.problem)),
    );
    if let Some(h) = name.strip_prefix("Unicycle") {
        let horizon: usize = h.parse().expect("UnicycleN");
        probs.push((
            name.clone(),
            Box::new(rnmpc_ocp::test_problems::UnicycleTracking::new(horizon)),
        ));
    }
    for (n, mut p) in probs {
        if n != name {
            continue;
        }
        let settings = Settings {
            print_level: 5,
            mu_strategy: if adaptive {
                MuStrategy::Adaptive
            } else {
                MuStrategy::Monotone
            },
            ..Settings::default()
        };
        let mut solver = Solver::new(&*p, settings).unwrap();
        solver.set_log_writer(Some(Box::new(std::io::stderr())));
        let sol = solver.solve(&mut *p, None).unwrap();
        eprintln!(
            "{:?} x = {:?} f = {} stats {:?}",
            sol.status, sol.x, sol.objective, sol.statistics
        );
    }
}
