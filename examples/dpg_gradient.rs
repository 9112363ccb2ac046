//! How well the policy-gradient learner's critic estimates the gradient of the
//! closed-loop cost, on several plant seeds.
//!
//! For each seed the robust NMPC runs `--transitions` steps with the scenario's
//! exploration and the critic fits one batch of all of them (no step is taken). It
//! prints the estimate `F w` of the per-step gradient along three directions of theta:
//! `dbar_0` (speed component), every `sigma_k` together, and `Lambda` scaled, and their
//! mean and spread over the seeds. The closed loop's own gradient along a direction can
//! be measured with `rl-rnmpc evaluate` on theta files moved along it (the change of the
//! mean `J` per lap over the step, divided by the lap's steps).
//!
//! ```sh
//! cargo run --release --example dpg_gradient -- --seeds 101,102,103,104
//! ```

use rl_rnmpc::Scenario;
use rl_rnmpc::policy_gradient::{DpgConfig, run_dpg};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut scenario_path = String::from("scenarios/wmr_paper.ron");
    let mut seeds: Vec<u64> = vec![101, 102, 103, 104];
    let mut transitions = 8000;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--scenario" => scenario_path = value()?,
            "--seeds" => {
                seeds = value()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            "--transitions" => transitions = value()?.parse()?,
            other => return Err(format!("unknown argument `{other}`").into()),
        }
    }
    let base = Scenario::load(&scenario_path)?;
    let layout = rl_rnmpc::mpc::build_ocp(&base, rnmpc_ocp::ocp::Scheme::Robust)?
        .layout()
        .theta;
    let p = layout.len();
    let mut directions: Vec<(&str, Vec<f64>)> = Vec::new();
    let mut d0 = vec![0.0; p];
    d0[layout.dbar(0)] = 1.0;
    directions.push(("dbar_0 (speed)", d0));
    let mut sig = vec![0.0; p];
    for k in 1..=layout.horizon {
        sig[layout.sigma(k)] = 1.0;
    }
    directions.push(("every sigma_k", sig));
    let mut lam = vec![0.0; p];
    let theta0 = base.theta.to_canonical();
    for i in 0..6 {
        lam[layout.lambda() + i] = theta0[layout.lambda() + i];
    }
    directions.push(("Lambda scaled", lam));
    let mut estimates = vec![Vec::new(); directions.len()];
    println!(
        "seed      {}",
        directions
            .iter()
            .map(|d| format!("{:>16}", d.0))
            .collect::<String>()
    );
    for &seed in &seeds {
        let mut scenario = base.clone();
        scenario.seeds.base = seed;
        let mut config = DpgConfig::from_scenario(&scenario);
        config.transitions = transitions;
        config.settings.batch_size = transitions;
        // No tie: the gradient in every canonical entry.
        config.ties = rl_rnmpc::scenario::ParameterTies::default();
        let mut gradient = Vec::new();
        run_dpg(
            &scenario,
            &config,
            &mut |r| {
                gradient.clone_from(&r.gradient);
                Ok(())
            },
            &mut |_| {},
        )?;
        print!("{seed:<9}");
        for (j, (_, dir)) in directions.iter().enumerate() {
            let g: f64 = gradient.iter().zip(dir).map(|(a, b)| a * b).sum();
            estimates[j].push(g);
            print!("{g:>16.3e}");
        }
        println!();
    }
    print!("mean     ");
    for e in &estimates {
        print!("{:>16.3e}", e.iter().sum::<f64>() / e.len() as f64);
    }
    println!();
    print!("std      ");
    for e in &estimates {
        let m = e.iter().sum::<f64>() / e.len() as f64;
        let v = e.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (e.len() as f64 - 1.0).max(1.0);
        print!("{:>16.3e}", v.sqrt());
    }
    println!();
    Ok(())
}
