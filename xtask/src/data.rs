//! The study's raw data (the CSV files `rl-rnmpc study` writes), read back as tables.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rnmpc_ocp::ocp::ThetaLayout;

/// A CSV file with a header row; cells are kept as text.
#[derive(Debug, Clone)]
pub struct Table {
    path: PathBuf,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| format!("{} is empty", path.display()))?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            let row: Vec<String> = line.split(',').map(str::to_string).collect();
            if row.len() != header.len() {
                return Err(format!(
                    "{}:{}: {} fields, the header has {}",
                    path.display(),
                    i + 2,
                    row.len(),
                    header.len()
                ));
            }
            rows.push(row);
        }
        Ok(Self {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Result<usize, String> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("{} has no column `{name}`", self.path.display()))
    }

    /// The rows.
    pub fn rows(&self) -> &[Vec<String>] {
        &self.rows
    }

    /// Cell `(row, col)` as a number (NaN when it does not parse).
    pub fn num(&self, row: usize, col: usize) -> f64 {
        self.rows[row][col].parse().unwrap_or(f64::NAN)
    }

    /// Row indices whose column `col` equals `value`.
    pub fn select(&self, col: usize, value: &str) -> Vec<usize> {
        (0..self.rows.len())
            .filter(|&r| self.rows[r][col] == value)
            .collect()
    }

    /// The numbers of column `name` over `rows`.
    pub fn values(&self, rows: &[usize], name: &str) -> Result<Vec<f64>, String> {
        let c = self.column(name)?;
        Ok(rows.iter().map(|&r| self.num(r, c)).collect())
    }
}

/// Everything the figures and the report read.
#[derive(Debug, Clone)]
pub struct StudyData {
    /// `steps.csv`.
    pub steps: Table,
    /// `laps.csv`.
    pub laps: Table,
    /// `updates.csv`.
    pub updates: Table,
    /// `predictions.csv`.
    pub predictions: Table,
    /// `solver.csv`.
    pub solver: Table,
    /// `reference.csv`.
    pub reference: Table,
    /// `obstacles.csv`.
    pub obstacles: Table,
    /// `theta.csv` (index, name, initial value).
    pub theta: Table,
    /// `meta.txt` as key-value pairs.
    pub meta: BTreeMap<String, String>,
    /// The seeds, in order.
    pub seeds: Vec<String>,
    /// `evaluation.csv`, when the study had a held-out evaluation.
    pub evaluation: Option<Table>,
}

/// The runs a learning seed can have, in the order of the report: the nominal and the
/// unlearned robust NMPC, and the learning runs of LSTDQ (`rl-rnmpc`, the paper's
/// RL-RNMPC) and of the policy gradient (`rl-dpg`).
pub const RUNS: [&str; 4] = ["nmpc", "rnmpc", "rl-rnmpc", "rl-dpg"];

/// The learning run of a learner (`lstdq`, `dpg`).
pub fn learning_run(method: &str) -> &'static str {
    if method == "dpg" {
        "rl-dpg"
    } else {
        "rl-rnmpc"
    }
}

impl StudyData {
    /// Reads the folder `dir`.
    pub fn read(dir: &Path) -> Result<Self, String> {
        let t = |name: &str| Table::read(&dir.join(name));
        let meta_path = dir.join("meta.txt");
        let meta_text = std::fs::read_to_string(&meta_path)
            .map_err(|e| format!("cannot read {}: {e}", meta_path.display()))?;
        let meta: BTreeMap<String, String> = meta_text
            .lines()
            .filter_map(|l| l.split_once('='))
            .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
            .collect();
        let seeds = meta
            .get("seeds")
            .map(|s| s.split_whitespace().map(str::to_string).collect())
            .unwrap_or_default();
        Ok(Self {
            steps: t("steps.csv")?,
            laps: t("laps.csv")?,
            updates: t("updates.csv")?,
            predictions: t("predictions.csv")?,
            solver: t("solver.csv")?,
            reference: t("reference.csv")?,
            obstacles: t("obstacles.csv")?,
            theta: t("theta.csv")?,
            evaluation: Table::read(&dir.join("evaluation.csv")).ok(),
            meta,
            seeds,
        })
    }

    /// The runs of [`RUNS`] that the data hold.
    pub fn runs(&self) -> Vec<&'static str> {
        let Ok(c) = self.laps.column("run") else {
            return Vec::new();
        };
        RUNS.into_iter()
            .filter(|r| self.laps.rows().iter().any(|row| row[c] == *r))
            .collect()
    }

    /// The learners that ran (`lstdq`, `dpg`), in the study's order.
    pub fn methods(&self) -> Vec<String> {
        self.meta
            .get("methods")
            .map(|s| s.split_whitespace().map(str::to_string).collect())
            .unwrap_or_else(|| vec!["lstdq".into()])
    }

    /// The scenario's default learner, whose parameter trajectories are plotted.
    pub fn default_method(&self) -> String {
        let m = self
            .meta
            .get("default_method")
            .cloned()
            .unwrap_or_else(|| "lstdq".into());
        if self.methods().contains(&m) {
            m
        } else {
            self.methods().into_iter().next().unwrap_or(m)
        }
    }

    /// Rows of `updates.csv` for `seed` and `method`.
    pub fn update_rows(&self, seed: &str, method: &str) -> Result<Vec<usize>, String> {
        let u = &self.updates;
        let (cs, cm) = (u.column("seed")?, u.column("method")?);
        Ok((0..u.rows().len())
            .filter(|&r| u.rows()[r][cs] == seed && u.rows()[r][cm] == method)
            .collect())
    }

    /// The first seed (the one whose parameter trajectories are plotted).
    pub fn first_seed(&self) -> &str {
        self.seeds.first().map_or("", String::as_str)
    }

    /// Rows of `table` for `seed` and `run`.
    pub fn rows_of(table: &Table, seed: &str, run: &str) -> Result<Vec<usize>, String> {
        let (cs, cr) = (table.column("seed")?, table.column("run")?);
        Ok((0..table.rows().len())
            .filter(|&r| table.rows()[r][cs] == seed && table.rows()[r][cr] == run)
            .collect())
    }

    /// Per-lap values of column `col` of `laps.csv` for `run`: one vector per seed.
    pub fn per_lap(&self, run: &str, col: &str) -> Result<Vec<Vec<f64>>, String> {
        self.seeds
            .iter()
            .map(|s| {
                let rows = Self::rows_of(&self.laps, s, run)?;
                self.laps.values(&rows, col)
            })
            .collect()
    }

    /// Theta's canonical layout, from `meta.txt`'s `theta_layout = nx nd horizon`.
    pub fn layout(&self) -> Result<ThetaLayout, String> {
        let value = self
            .meta
            .get("theta_layout")
            .ok_or("meta.txt has no theta_layout (written by an older study: rerun it)")?;
        let parts: Vec<usize> = value
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("meta.txt: theta_layout = {value:?}: {e}"))?;
        let [nx, nd, horizon] = parts[..] else {
            return Err(format!(
                "meta.txt: theta_layout = {value:?}: want three numbers (nx nd horizon)"
            ));
        };
        let layout = ThetaLayout { nx, nd, horizon };
        let rows = self.theta.rows().len();
        if rows != layout.len() {
            return Err(format!(
                "theta.csv has {rows} entries, theta_layout = {value:?} has {}",
                layout.len()
            ));
        }
        Ok(layout)
    }

    /// The names of theta's entries, canonical order ([`ThetaLayout::name`]).
    pub fn theta_names(&self) -> Result<Vec<String>, String> {
        let layout = self.layout()?;
        Ok((0..layout.len()).map(|i| layout.name(i)).collect())
    }

    /// The horizon `N` (the number of `sigma_k`).
    pub fn horizon(&self) -> Result<usize, String> {
        Ok(self.layout()?.horizon)
    }

    /// A meta value as a number.
    pub fn meta_num(&self, key: &str) -> Option<f64> {
        self.meta.get(key).and_then(|v| v.parse().ok())
    }
}

/// Mean and sample standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// The `q`-quantile of `v` (nearest rank; NaN when empty).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let i = ((s.len() as f64 - 1.0) * q).round() as usize;
    s[i.min(s.len() - 1)]
}
