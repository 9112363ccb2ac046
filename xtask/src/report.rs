//! `report.md`: the setup, a table per scheme, the learned theta, the wall times, the
//! pictures, and the comparison with the paper's claims, in words computed from the data.

use std::fmt::Write as _;

use crate::data::{StudyData, Table, learning_run, mean_std, quantile};

/// What the report says about the run besides the data.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The scenario file and its FNV-1a hash.
    pub scenario: String,
    /// Hash of the scenario file.
    pub scenario_hash: String,
    /// `git rev-parse HEAD` (with `-dirty` for local changes).
    pub revision: String,
    /// Machine description.
    pub machine: String,
    /// Whether this was `--quick`.
    pub quick: bool,
    /// Wall times `(stage, seconds)`.
    pub timings: Vec<(String, f64)>,
    /// The figures written.
    pub figures: Vec<String>,
}

fn solver_value(d: &StudyData, run: &str, col: &str) -> Result<Vec<f64>, String> {
    d.seeds
        .iter()
        .map(|s| {
            let rows = StudyData::rows_of(&d.solver, s, run)?;
            Ok(d.solver
                .values(&rows, col)?
                .first()
                .copied()
                .unwrap_or(f64::NAN))
        })
        .collect()
}

fn fmt_ms(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "–".into()
    }
}

/// The mean of the last `k` laps' costs of `run`, averaged over the seeds.
fn tail_mean(d: &StudyData, run: &str, k: usize) -> Result<f64, String> {
    let per_seed = d.per_lap(run, "cost")?;
    let tails: Vec<f64> = per_seed
        .iter()
        .filter(|v| !v.is_empty())
        .map(|v| {
            let t = &v[v.len().saturating_sub(k)..];
            t.iter().sum::<f64>() / t.len() as f64
        })
        .collect();
    Ok(mean_std(&tails).0)
}

/// Writes the report's text.
pub fn write(d: &StudyData, setup: &Setup) -> Result<String, String> {
    let mut r = String::new();
    let meta = |k: &str| d.meta.get(k).cloned().unwrap_or_else(|| "?".into());
    let _ = writeln!(
        r,
        "# Reproduction: approximate robust NMPC tuned by reinforcement learning\n"
    );
    if setup.quick {
        let _ = writeln!(
            r,
            "**Quick run** (`--quick`): {} laps instead of the study's 25. The numbers are \
             real but too few for conclusions.\n",
            meta("laps")
        );
    }
    let _ = writeln!(r, "## Setup\n");
    let _ = writeln!(r, "| | |\n|---|---|");
    let _ = writeln!(
        r,
        "| scenario | `{}` (`{}`, FNV-1a `{}`) |",
        meta("scenario"),
        setup.scenario,
        setup.scenario_hash
    );
    let _ = writeln!(r, "| learning seeds | {} |", meta("seeds"));
    if d.evaluation.is_some() {
        let _ = writeln!(
            r,
            "| held-out evaluation seeds | {} ({} laps each) |",
            meta("eval_seeds"),
            meta("eval_laps")
        );
    }
    let _ = writeln!(
        r,
        "| plant disturbances | d1 ~ N({}, {}^2), d2 ~ N({}, {}^2) |",
        meta("mean_d1"),
        meta("std_d1"),
        meta("mean_d2"),
        meta("std_d2")
    );
    let _ = writeln!(
        r,
        "| laps per closed loop | {} ({} steps each) |",
        meta("laps"),
        meta("lap_steps")
    );
    let _ = writeln!(
        r,
        "| learners | {} (the scenario's default: `{}`), {} transitions each |",
        d.methods()
            .iter()
            .map(|m| format!("`{m}`"))
            .collect::<Vec<_>>()
            .join(", "),
        d.default_method(),
        meta("transitions"),
    );
    let _ = writeln!(
        r,
        "| LSTDQ | batches of {}, step size {}, trust region {}, Hessian of Q: {}, value baseline: {} |",
        meta("batch_size"),
        meta("step_size"),
        meta("max_step_norm"),
        meta("hessian"),
        meta("value_baseline")
    );
    if d.methods().iter().any(|m| m == "dpg") {
        let _ = writeln!(r, "| policy gradient | {} |", meta("dpg"));
    }
    let _ = writeln!(r, "| margin | {} |", meta("margin"));
    let _ = writeln!(r, "| git revision | `{}` |", setup.revision);
    let _ = writeln!(r, "| machine | {} |", setup.machine);
    let _ = writeln!(r, "| worker threads | {} |", meta("threads"));
    let _ = writeln!(r);
    let _ = writeln!(
        r,
        "On each learning seed, all on the same plant disturbances (common random numbers, \
         one stream per seed):\n\n\
         * `nmpc`: the nominal NMPC;\n\
         * `rnmpc`: the approximate robust NMPC at the initial theta;\n\
         * `rl-rnmpc`: the robust NMPC learning on-line with second-order LSTDQ \
         (exploration on the action, one update per batch): the paper's RL-RNMPC curve;\n\
         * `rl-dpg`: the robust NMPC learning on-line with the deterministic policy \
         gradient.\n\n\
         The learning runs carry their exploration noise, so their laps are not a measure \
         of the learned parameters. Those are judged in the held-out evaluation below: \
         frozen, without exploration, on plant seeds no learning run used, each paired \
         with the unlearned robust NMPC on the same disturbances.\n"
    );

    let _ = writeln!(r, "## Results per scheme\n");
    let _ = writeln!(
        r,
        "J is the sum of the stage cost over a lap (mean ± standard deviation over all laps \
         and seeds; \"last 5\" is the mean over the last five laps). A violating step has \
         the robot inside an obstacle; the clearance is `min_j -h_j` (negative inside). \
         Failed solves count every NLP attempt that did not converge (retries included); \
         fallback steps ran the previous plan's next input or the clipped reference.\n"
    );
    let _ = writeln!(
        r,
        "| run | J mean ± std | J last 5 | violating steps (total) | min clearance (worst lap) | \
         failed policy solves | fallback steps | dropped transitions | time per step median / p90 [ms] | \
         iterations median / p90 / max |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|");
    for run in d.runs() {
        let costs: Vec<f64> = d.per_lap(run, "cost")?.concat();
        let (m, s) = mean_std(&costs);
        let viol: f64 = d.per_lap(run, "violation_steps")?.concat().iter().sum();
        let clear = d
            .per_lap(run, "min_clearance")?
            .concat()
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        let sum = |c: &str| -> Result<f64, String> { Ok(solver_value(d, run, c)?.iter().sum()) };
        let med = mean_std(&solver_value(d, run, "time_median_ms")?).0;
        let p90 = mean_std(&solver_value(d, run, "time_p90_ms")?).0;
        let it = |c: &str| -> Result<String, String> {
            let v = quantile(&solver_value(d, run, c)?, 1.0);
            Ok(if v.is_finite() {
                format!("{v:.0}")
            } else {
                "–".into()
            })
        };
        let iterations = format!(
            "{} / {} / {}",
            it("iter_median")?,
            it("iter_p90")?,
            it("iter_max")?
        );
        let _ = writeln!(
            r,
            "| `{run}` | {m:.3} ± {s:.3} | {:.3} | {viol} | {clear:.4} | {} | {} | {} | {} / {} | {iterations} |",
            tail_mean(d, run, 5)?,
            sum("policy_failed")?,
            sum("fallback_steps")?,
            sum("dropped")?,
            fmt_ms(med),
            fmt_ms(p90),
        );
    }
    if d.seeds.len() > 1 {
        let _ = writeln!(
            r,
            "\nAcross the {} seeds (each seed's mean J over its laps):\n",
            d.seeds.len()
        );
        let _ = writeln!(r, "| run | mean | std | min | max |\n|---|---|---|---|---|");
        for run in d.runs() {
            let per_seed: Vec<f64> = d
                .per_lap(run, "cost")?
                .iter()
                .map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64)
                .collect();
            let (m, s) = mean_std(&per_seed);
            let _ = writeln!(
                r,
                "| `{run}` | {m:.3} | {s:.3} | {:.3} | {:.3} |",
                quantile(&per_seed, 0.0),
                quantile(&per_seed, 1.0)
            );
        }
    }

    // The learned theta of the first seed and the default learner.
    let names = d.theta_names()?;
    let u = &d.updates;
    let method = d.default_method();
    let rows = d.update_rows(d.first_seed(), &method)?;
    let initial: Vec<f64> = (0..d.theta.rows().len())
        .map(|i| d.theta.num(i, 2))
        .collect();
    let learned: Vec<f64> = match rows.last() {
        Some(&last) => names
            .iter()
            .map(|n| u.column(n).map(|c| u.num(last, c)))
            .collect::<Result<_, _>>()?,
        None => initial.clone(),
    };
    let at = |name: &str| {
        names
            .iter()
            .position(|n| n == name)
            .map_or(f64::NAN, |i| learned[i])
    };
    let _ = writeln!(
        r,
        "\n## The learned theta (`{method}`, seed {}, after {} updates)\n",
        d.first_seed(),
        rows.len()
    );
    let _ = writeln!(r, "`M` (rows):\n");
    for i in 0..3 {
        let _ = writeln!(
            r,
            "    [{:>10.4e} {:>10.4e} {:>10.4e}]",
            at(&format!("M_{i}_0")),
            at(&format!("M_{i}_1")),
            at(&format!("M_{i}_2"))
        );
    }
    let _ = writeln!(
        r,
        "\n`Lambda` (rows; initial `diag(std_d1^2, std_d2^2, std_d2^2)`):\n"
    );
    for i in 0..3 {
        let e = |j: usize| {
            let (a, b) = if i <= j { (i, j) } else { (j, i) };
            at(&format!("Lambda_{a}_{b}"))
        };
        let _ = writeln!(r, "    [{:>10.4e} {:>10.4e} {:>10.4e}]", e(0), e(1), e(2));
    }
    let n = d.horizon()?;
    let _ = writeln!(
        r,
        "\n| stage k | dbar_k (d_a, d_b, d_c) | sigma_k initial | sigma_k learned |\n|---|---|---|---|"
    );
    let mut grew = 0;
    let mut shrank = 0;
    for k in 0..n {
        let sig = format!("sigma_{}", k + 1);
        let s0 = names
            .iter()
            .position(|x| *x == sig)
            .map_or(f64::NAN, |i| initial[i]);
        let s1 = at(&sig);
        if s1 > s0 * (1.0 + 1e-6) {
            grew += 1;
        } else if s1 < s0 * (1.0 - 1e-6) {
            shrank += 1;
        }
        let _ = writeln!(
            r,
            "| {k} | {:.3e}, {:.3e}, {:.3e} | {s0:.4} (k = {}) | {s1:.4} |",
            at(&format!("dbar_{k}_0")),
            at(&format!("dbar_{k}_1")),
            at(&format!("dbar_{k}_2")),
            k + 1
        );
    }
    let _ = writeln!(
        r,
        "\nThe full trajectories are in `m.csv`, `dbar.csv`, `sigma.csv`, `lambda.csv`, and \
         every learner's final theta in `data/theta_learned_<method>_<seed>.ron` (readable \
         by `rl-rnmpc solve --theta`, `closed-loop --theta` and `evaluate --theta`)."
    );

    let _ = writeln!(r, "\n## Wall time\n");
    let _ = writeln!(r, "| stage | seconds |\n|---|---|");
    for (stage, t) in &setup.timings {
        let _ = writeln!(r, "| {stage} | {t:.1} |");
    }
    for run in d.runs() {
        let w: f64 = solver_value(d, run, "wall_s")?.iter().sum();
        let _ = writeln!(
            r,
            "| closed loop `{run}` (summed over seeds; runs overlap in parallel) | {w:.1} |"
        );
    }

    let _ = writeln!(r, "\n## Figures\n");
    for f in &setup.figures {
        let caption = match f.as_str() {
            "traj" => {
                "Fig. traj: reference, obstacles, the last lap of each run, and predicted uncertainty ellipses (the `(px, py)` block of `Sigma_k` scaled by the margin's radius) of the robust runs near each obstacle."
            }
            "cost" => "Fig. J: closed-loop cost per lap, the runs on common random numbers.",
            "m" => "Fig. M: the entries of `M` against the updates.",
            "dbar" => {
                "Fig. dbar: `dbar_k` against the updates, per component and stage, and per stage after the last update."
            }
            "sigma" => "Fig. sigma: `sigma_k` against the updates, and per stage.",
            "lambda" => {
                "`Lambda` against the updates, with the plant's covariance (its `d_b` and `d_c` are one `d2`, so `Lambda_1_2 = std_d2^2` would be justified)."
            }
            "violations" => "Steps inside an obstacle and the minimum clearance per lap.",
            "td" => "Mean and RMS TD error, and the conditioning of `A`, per update.",
            "solver" => "Time per step (median per lap) and steps whose policy solve failed.",
            _ => "",
        };
        let _ = writeln!(r, "![{f}]({f}.png)\n\n{caption} (`{f}.csv`, `{f}.svg`)\n");
    }

    if let Some(e) = &d.evaluation {
        evaluation_section(&mut r, d, e)?;
    }
    claims(&mut r, d, grew, shrank, n)?;
    Ok(r)
}

/// One row of `evaluation.csv`.
struct EvalRow {
    candidate: String,
    mean_cost: f64,
    change: f64,
    lower: f64,
    upper: f64,
    percent: f64,
    violating: f64,
    failed: f64,
}

fn eval_rows(e: &Table, reference: &str) -> Result<Vec<EvalRow>, String> {
    let rows = e.select(e.column("reference")?, reference);
    let c = e.column("candidate")?;
    let col = |name: &str| e.values(&rows, name);
    let (m, ch, lo, hi, pc, v, f) = (
        col("mean_cost")?,
        col("change")?,
        col("change_lower")?,
        col("change_upper")?,
        col("change_percent")?,
        col("violating_steps")?,
        col("failed_solves")?,
    );
    Ok(rows
        .iter()
        .enumerate()
        .map(|(i, &r)| EvalRow {
            candidate: e.rows()[r][c].clone(),
            mean_cost: m[i],
            change: ch[i],
            lower: lo[i],
            upper: hi[i],
            percent: pc[i],
            violating: v[i],
            failed: f[i],
        })
        .collect())
}

/// What an interval says, in words.
fn verdict(row: &EvalRow) -> &'static str {
    if row.upper < 0.0 {
        "lower"
    } else if row.lower > 0.0 {
        "higher"
    } else {
        "not distinguishable"
    }
}

/// The violating steps the targets allow: 5 in 5 seeds of 25 laps, pro rata.
fn allowed_violations(d: &StudyData) -> f64 {
    let seeds = d
        .meta
        .get("eval_seeds")
        .map_or(0, |s| s.split_whitespace().count()) as f64;
    let laps = d.meta_num("eval_laps").unwrap_or(0.0);
    5.0 * seeds * laps / 125.0
}

fn is_sweep(name: &str) -> bool {
    name.starts_with("sigma=") || name.starts_with("lambda*")
}

fn evaluation_section(r: &mut String, d: &StudyData, e: &Table) -> Result<(), String> {
    let rows = eval_rows(e, "rnmpc")?;
    let vs_nmpc = eval_rows(e, "nmpc")?;
    let _ = writeln!(r, "## Held-out evaluation\n");
    let _ = writeln!(
        r,
        "Every candidate ran {} laps on each of the evaluation seeds {} (no exploration, \
         no learning). The change is that of the mean J per lap against `rnmpc` (the \
         unlearned robust NMPC), paired per seed (same disturbances), with the 95 % \
         Student-t interval over the seeds; `lstdq@S` / `dpg@S` are the thetas learned on \
         seed S, `@all` their per-seed mean over the learning seeds; `sigma=V` and \
         `lambda*F` are the yardstick (every `sigma_k = V`; `Lambda` scaled by `F`).\n",
        d.meta.get("eval_laps").map_or("?", String::as_str),
        d.meta.get("eval_seeds").map_or("?", String::as_str),
    );
    let _ = writeln!(
        r,
        "| candidate | mean J | change against `rnmpc` [95 % interval] | change % | against `nmpc` | violating steps | failed solves | verdict |\n|---|---|---|---|---|---|---|---|"
    );
    for row in &rows {
        let against_nmpc = vs_nmpc
            .iter()
            .find(|v| v.candidate == row.candidate)
            .filter(|_| row.candidate != "nmpc")
            .map_or("–".to_string(), |v| {
                format!("{:+.4} [{:+.4}, {:+.4}]", v.change, v.lower, v.upper)
            });
        let (change, pct, ver) = if row.candidate == "rnmpc" {
            ("–".to_string(), "–".to_string(), "reference")
        } else {
            (
                format!("{:+.4} [{:+.4}, {:+.4}]", row.change, row.lower, row.upper),
                format!("{:+.2}", row.percent),
                verdict(row),
            )
        };
        let _ = writeln!(
            r,
            "| `{}` | {:.4} | {change} | {pct} | {against_nmpc} | {} | {} | {ver} |",
            row.candidate, row.mean_cost, row.violating, row.failed
        );
    }
    let allowed = allowed_violations(d);
    let best = rows
        .iter()
        .filter(|x| is_sweep(&x.candidate) && x.violating <= allowed)
        .min_by(|a, b| a.change.total_cmp(&b.change));
    let _ = writeln!(r);
    match best {
        Some(b) => {
            let _ = writeln!(
                r,
                "The yardstick: the best simple tuning with at most {allowed:.1} violating \
                 steps (5 per 5 x 25 laps, pro rata) is `{}`, {:+.4} ({:+.2} %) per lap.\n",
                b.candidate, b.change, b.percent
            );
        }
        None => {
            let _ = writeln!(
                r,
                "No yardstick candidate stays within {allowed:.1} violating steps.\n"
            );
        }
    }
    Ok(())
}

fn claims(
    r: &mut String,
    d: &StudyData,
    grew: usize,
    shrank: usize,
    n: usize,
) -> Result<(), String> {
    let _ = writeln!(r, "## Against the paper's claims\n");
    let _ = writeln!(
        r,
        "Every verdict below is computed from the held-out evaluation's intervals, not from \
         single-seed means.\n"
    );
    let Some(e) = &d.evaluation else {
        let _ = writeln!(
            r,
            "The study ran without a held-out evaluation: no verdict on the closed-loop cost."
        );
        return Ok(());
    };
    let rows = eval_rows(e, "rnmpc")?;
    let vs_nmpc = eval_rows(e, "nmpc")?;
    let allowed = allowed_violations(d);
    let best = rows
        .iter()
        .filter(|x| is_sweep(&x.candidate) && x.violating <= allowed)
        .min_by(|a, b| a.change.total_cmp(&b.change));
    let _ = writeln!(
        r,
        "1. *Learning lowers the closed-loop cost below the unlearned RNMPC and the nominal \
         NMPC.*"
    );
    for m in d.methods() {
        let prefix = format!("{m}@");
        let learned: Vec<&EvalRow> = rows
            .iter()
            .filter(|x| x.candidate.starts_with(&prefix))
            .collect();
        let single: Vec<&&EvalRow> = learned
            .iter()
            .filter(|x| !x.candidate.ends_with("@all"))
            .collect();
        let lower = single.iter().filter(|x| x.upper < 0.0).count();
        let below_nmpc = single
            .iter()
            .filter(|x| {
                vs_nmpc
                    .iter()
                    .any(|v| v.candidate == x.candidate && v.upper < 0.0)
            })
            .count();
        let headline = learned
            .iter()
            .find(|x| x.candidate.ends_with("@all"))
            .or(single.first().map(|v| &**v))
            .copied();
        let Some(h) = headline else { continue };
        let target = match best {
            Some(b) => {
                let met = h.upper < 0.0
                    && h.change <= b.change
                    && h.violating <= allowed * (single.len().max(1) as f64);
                format!(
                    "; against the yardstick's best `{}` ({:+.4}): target **{}**",
                    b.candidate,
                    b.change,
                    if met { "met" } else { "not met" }
                )
            }
            None => String::new(),
        };
        let _ = writeln!(
            r,
            "   * `{m}` (learning run `{}`): {lower} of {} learned thetas lower J against \
             `rnmpc` (interval below zero) and {below_nmpc} against `nmpc`; `{}`: {:+.4} \
             [{:+.4}, {:+.4}] per lap ({:+.2} %), {} violating steps: the claim **{}**{target}.",
            learning_run(&m),
            single.len(),
            h.candidate,
            h.change,
            h.lower,
            h.upper,
            h.percent,
            h.violating,
            if h.upper < 0.0 {
                "holds against rnmpc"
            } else if h.lower > 0.0 {
                "does not hold: the cost is higher"
            } else {
                "is not shown: the interval contains zero"
            },
        );
    }
    let _ = writeln!(
        r,
        "2. *Learning grows most sigma_k and shrinks some.* `{}` on seed {}: {grew} of the \
         {n} `sigma_k` grew and {shrank} shrank (the rest moved by less than 1e-6 relative).",
        d.default_method(),
        d.first_seed()
    );
    let viol = |name: &str| {
        rows.iter()
            .find(|x| x.candidate == name)
            .map(|x| x.violating)
    };
    if let (Some(vn), Some(vr)) = (viol("nmpc"), viol("rnmpc")) {
        let cost = rows.iter().find(|x| x.candidate == "nmpc");
        let _ = writeln!(
            r,
            "3. *The robust NMPC avoids the obstacles the nominal one hits.* Violating steps \
             on the held-out seeds: `nmpc` {vn}, `rnmpc` {vr}; the nominal NMPC's cost \
             against `rnmpc`: {}.",
            cost.map_or("–".to_string(), |c| format!(
                "{:+.4} [{:+.4}, {:+.4}] ({})",
                c.change,
                c.lower,
                c.upper,
                verdict(c)
            ))
        );
    }
    let _ = writeln!(
        r,
        "\nWhere this reproduction differs from the paper (`docs/learning.md`): the paper's \
         step size `alpha = 1e-6` barely moves theta on this scenario, so the scenario sets \
         its own; the Newton step uses a truncated-SVD pseudo-inverse because `A` is \
         singular (rank about 71 of 75); solves that fail are retried and, if they still \
         fail, the plant runs on a fallback input and the transition is dropped (counted \
         above); the policy-gradient learner is not in the paper."
    );
    Ok(())
}
