//! The iteration log of one named test problem (a Hock-Schittkowski or outcome problem's
//! name, or `Unicycle<N>` for the unicycle tracking OCP of horizon `N`), with monotone mu
//! or with `--adaptive`:
//!
//! ```text
//! cargo run --release -p rnmpc-ocp --example solve_log -- HS071
//! cargo run --release -p rnmpc-ocp --example solve_log -- Unicycle30 --adaptive
//! ```
//!
//! Exits with status 2 when no problem has that name.
use rnmpc_ocp::nlp::{MuStrategy, Settings, Solver};
use rnmpc_ocp::test_problems::{hock_schittkowski, outcome::outcome_problems};

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let adaptive = args.iter().any(|a| a == "--adaptive");
    let Some(name) = args.iter().find(|a| !a.starts_with("--")).cloned() else {
        eprintln!("usage: solve_log NAME [--adaptive]");
        return std::process::ExitCode::from(2);
    };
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
        let Ok(horizon) = h.parse::<usize>() else {
            eprintln!("`{name}`: Unicycle<N> needs a horizon N");
            return std::process::ExitCode::from(2);
        };
        probs.push((
            name.clone(),
            Box::new(rnmpc_ocp::test_problems::UnicycleTracking::new(horizon)),
        ));
    }
    let Some((_, mut p)) = probs.into_iter().find(|(n, _)| *n == name) else {
        eprintln!("no test problem is named `{name}`");
        return std::process::ExitCode::from(2);
    };
    {
        let settings = Settings {
            print_level: 5,
            mu_strategy: if adaptive {
                MuStrategy::Adaptive
            } else {
                MuStrategy::Monotone
            },
            ..Settings::default()
        };
        let mut solver = Solver::new(&*p, settings).expect("a valid problem");
        solver.set_log_writer(Some(Box::new(std::io::stderr())));
        let sol = solver.solve(&mut *p, None).expect("the solve runs");
        eprintln!(
            "{:?} x = {:?} f = {} stats {:?}",
            sol.status, sol.x, sol.objective, sol.statistics
        );
    }
    std::process::ExitCode::SUCCESS
}
