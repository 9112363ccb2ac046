//! The figures: each one writes `NAME.csv` (the plotted numbers), `NAME.svg` and
//! `NAME.png`. Text is laid out with the embedded DejaVu Sans (plotters' `ab_glyph`
//! backend), so nothing depends on the machine's fonts.

use std::fmt::Write as _;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::data::{StudyData, quantile};

/// Every figure's name, in the report's order.
pub const FIGURES: [&str; 10] = [
    "traj",
    "cost",
    "m",
    "dbar",
    "sigma",
    "lambda",
    "violations",
    "td",
    "solver",
    "evaluation",
];

const FONT: &str = "sans-serif";

/// Registers the embedded font (once per process).
pub fn register_font() -> Result<(), String> {
    static BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
    plotters::style::register_font(FONT, FontStyle::Normal, BYTES)
        .map_err(|_| "the embedded font does not parse".to_string())
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The colour of a run.
fn run_color(run: &str) -> RGBColor {
    match run {
        "nmpc" => RGBColor(214, 39, 40),
        "rnmpc" => RGBColor(31, 119, 180),
        "rl-rnmpc" => RGBColor(255, 127, 14),
        "rl-dpg" => RGBColor(148, 103, 189),
        _ => RGBColor(44, 160, 44),
    }
}

/// A colour of a sequence of `n` lines (stages, entries): a blue-to-red ramp.
fn ramp(i: usize, n: usize) -> RGBColor {
    let t = if n > 1 {
        i as f64 / (n - 1) as f64
    } else {
        0.0
    };
    let lerp = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(lerp(40.0, 220.0), lerp(80.0, 60.0), lerp(200.0, 40.0))
}

const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
];

/// One line of a panel.
#[derive(Clone)]
struct Line {
    label: Option<String>,
    points: Vec<(f64, f64)>,
    color: RGBColor,
    width: u32,
    dashed: bool,
    markers: bool,
}

impl Line {
    fn new(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            label: Some(label.into()),
            points,
            color,
            width: 2,
            dashed: false,
            markers: false,
        }
    }

    fn unlabelled(points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            label: None,
            ..Self::new("", points, color)
        }
    }

    fn dashed(mut self) -> Self {
        self.dashed = true;
        self.width = 1;
        self
    }

    fn markers(mut self) -> Self {
        self.markers = true;
        self
    }
}

/// A filled polygon (an obstacle, an ellipse, a band).
#[derive(Clone)]
struct Shape {
    points: Vec<(f64, f64)>,
    color: RGBColor,
    alpha: f64,
    /// Also draw the outline.
    outline: bool,
}

/// A panel: axes, lines and shapes.
#[derive(Clone)]
struct Panel {
    title: String,
    x_label: String,
    y_label: String,
    lines: Vec<Line>,
    shapes: Vec<Shape>,
    log_y: bool,
    equal_aspect: bool,
    /// A fixed view `((x0, x1), (y0, y1))` instead of the data's range.
    view: Option<((f64, f64), (f64, f64))>,
    /// Whether x takes integer values (laps, updates, stages): labels without decimals.
    integer_x: bool,
    /// Names of the integer x values (categories), if any.
    x_names: Vec<String>,
}

impl Panel {
    fn new(title: impl Into<String>, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            lines: Vec::new(),
            shapes: Vec::new(),
            log_y: false,
            equal_aspect: false,
            view: None,
            integer_x: !matches!(x_label, "px [m]"),
            x_names: Vec::new(),
        }
    }

    fn range(&self) -> ((f64, f64), (f64, f64)) {
        let pts = self
            .lines
            .iter()
            .flat_map(|l| l.points.iter())
            .chain(self.shapes.iter().flat_map(|s| s.points.iter()))
            .filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.log_y || p.1 > 0.0));
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            return ((0.0, 1.0), (if self.log_y { 0.1 } else { 0.0 }, 1.0));
        }
        let pad = |a: f64, b: f64| {
            let w = b - a;
            if w.abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300) {
                // A constant: show it in the middle of a unit-wide range.
                let h = if a == 0.0 { 1.0 } else { 0.5 * a.abs() };
                (a - h, b + h)
            } else {
                (a - 0.05 * w, b + 0.05 * w)
            }
        };
        let (x0, x1) = pad(x0, x1);
        let (y0, y1) = if self.log_y {
            (y0 / 1.5, y1 * 1.5)
        } else {
            pad(y0, y1)
        };
        ((x0, x1), (y0, y1))
    }

    fn x_tick(&self, x: f64) -> String {
        if !self.x_names.is_empty() {
            let i = x.round();
            return if (x - i).abs() < 1e-9 && i >= 0.0 {
                self.x_names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            };
        }
        if self.integer_x {
            if (x - x.round()).abs() < 1e-9 {
                format!("{:.0}", x)
            } else {
                String::new()
            }
        } else {
            format!("{x:.1}")
        }
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let ((mut x0, mut x1), (mut y0, mut y1)) = self.view.unwrap_or_else(|| self.range());
        if self.equal_aspect {
            let (w, h) = area.dim_in_pixel();
            let (w, h) = (f64::from(w.max(1)) - 70.0, f64::from(h.max(1)) - 70.0);
            let (sx, sy) = ((x1 - x0) / w.max(1.0), (y1 - y0) / h.max(1.0));
            let s = sx.max(sy);
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            (x0, x1) = (cx - 0.5 * s * w, cx + 0.5 * s * w);
            (y0, y1) = (cy - 0.5 * s * h, cy + 0.5 * s * h);
        }
        let mut builder = ChartBuilder::on(area);
        builder
            .caption(&self.title, (FONT, 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(62);
        if self.log_y {
            let mut chart = builder
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(self.x_label.as_str())
                .y_desc(self.y_label.as_str())
                .x_label_formatter(&|x| self.x_tick(*x))
                .x_labels(if self.x_names.is_empty() {
                    10
                } else {
                    3 * self.x_names.len() + 3
                })
                .light_line_style(RGBColor(238, 238, 238))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .draw()
                .map_err(err)?;
            self.draw_content(&mut chart)
        } else {
            let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(self.x_label.as_str())
                .y_desc(self.y_label.as_str())
                .x_label_formatter(&|x| self.x_tick(*x))
                .x_labels(if self.x_names.is_empty() {
                    10
                } else {
                    3 * self.x_names.len() + 3
                })
                .light_line_style(RGBColor(238, 238, 238))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .draw()
                .map_err(err)?;
            self.draw_content(&mut chart)
        }
    }

    fn draw_content<'a, DB, X, Y>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    ) -> Result<(), String>
    where
        DB: DrawingBackend + 'a,
        X: Ranged<ValueType = f64>,
        Y: Ranged<ValueType = f64>,
    {
        for s in &self.shapes {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    s.points.clone(),
                    s.color.mix(s.alpha).filled(),
                )))
                .map_err(err)?;
            if s.outline {
                chart
                    .draw_series(LineSeries::new(s.points.clone(), s.color.stroke_width(1)))
                    .map_err(err)?;
            }
        }
        let mut labelled = false;
        for l in &self.lines {
            let style = l.color.stroke_width(l.width);
            let pts: Vec<(f64, f64)> = l
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.log_y || p.1 > 0.0))
                .collect();
            if pts.is_empty() {
                continue;
            }
            // With a fixed view, only the runs of points inside it are drawn (plotters
            // would pin the others to the frame), and the legend stays with the full view.
            let segments: Vec<&[(f64, f64)]> = match self.view {
                Some(((x0, x1), (y0, y1))) => pts
                    .split(|p| !(p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1))
                    .filter(|r| r.len() > 1)
                    .collect(),
                None => vec![pts.as_slice()],
            };
            for (i, run) in segments.into_iter().enumerate() {
                let anno = if l.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(run.to_vec(), 6, 4, style))
                        .map_err(err)?
                } else {
                    chart
                        .draw_series(LineSeries::new(run.to_vec(), style))
                        .map_err(err)?
                };
                if let (Some(label), 0, None) = (&l.label, i, self.view) {
                    let c = l.color;
                    anno.label(label.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                    });
                    labelled = true;
                }
                if l.markers {
                    let c = l.color;
                    chart
                        .draw_series(run.iter().map(|&p| Circle::new(p, 2, c.filled())))
                        .map_err(err)?;
                }
            }
        }
        if labelled {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 13))
                .draw()
                .map_err(err)?;
        }
        Ok(())
    }
}

/// A figure: panels on a grid, and the numbers behind it.
pub struct Figure {
    name: String,
    size: (u32, u32),
    grid: (usize, usize),
    panels: Vec<Panel>,
    csv: String,
}

impl Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let areas = root.split_evenly(self.grid);
        for (p, a) in self.panels.iter().zip(areas.iter()) {
            p.draw(a)?;
        }
        root.present().map_err(err)
    }

    /// Writes `NAME.csv`, `NAME.svg` and `NAME.png` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), String> {
        let stem = dir.join(&self.name);
        std::fs::write(stem.with_extension("csv"), &self.csv)
            .map_err(|e| format!("cannot write {}.csv: {e}", stem.display()))?;
        let svg = stem.with_extension("svg");
        self.draw(&SVGBackend::new(&svg, self.size).into_drawing_area())?;
        let png = stem.with_extension("png");
        self.draw(&BitMapBackend::new(&png, self.size).into_drawing_area())?;
        Ok(())
    }
}

fn ellipse(center: (f64, f64), a: [f64; 4], r: f64) -> Vec<(f64, f64)> {
    // Points c + r L (cos t, sin t) with L L' = [[a0, a1], [a2, a3]] (Cholesky).
    let l11 = a[0].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { a[2] / l11 } else { 0.0 };
    let l22 = (a[3] - l21 * l21).max(0.0).sqrt();
    (0..=48)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / 48.0;
            let (c, s) = (t.cos(), t.sin());
            (center.0 + r * l11 * c, center.1 + r * (l21 * c + l22 * s))
        })
        .collect()
}

fn last_lap_path(d: &StudyData, seed: &str, run: &str) -> Result<Vec<(f64, f64)>, String> {
    let rows = StudyData::rows_of(&d.steps, seed, run)?;
    let laps = d.steps.values(&rows, "lap")?;
    let last = laps.iter().copied().fold(0.0, f64::max);
    let (px, py) = (d.steps.values(&rows, "px")?, d.steps.values(&rows, "py")?);
    Ok(laps
        .iter()
        .zip(px.iter().zip(&py))
        .filter(|(l, _)| **l == last)
        .map(|(_, (&x, &y))| (x, y))
        .collect())
}

/// Fig. traj.
fn traj(d: &StudyData) -> Result<Figure, String> {
    let seed = d.first_seed();
    let mut p = Panel::new(
        "closed-loop paths (last lap) and predicted uncertainty ellipses",
        "px [m]",
        "py [m]",
    );
    p.equal_aspect = true;
    let mut csv = String::from("series,px,py\n");
    let o = &d.obstacles;
    for r in 0..o.rows().len() {
        let (cx, cy, ax, ay) = (o.num(r, 0), o.num(r, 1), o.num(r, 2), o.num(r, 3));
        let pts = ellipse((cx, cy), [ax * ax, 0.0, 0.0, ay * ay], 1.0);
        for &(x, y) in &pts {
            let _ = writeln!(csv, "obstacle_{r},{x},{y}");
        }
        p.shapes.push(Shape {
            points: pts,
            color: RGBColor(120, 120, 120),
            alpha: 0.35,
            outline: false,
        });
    }
    let all: Vec<usize> = (0..d.reference.rows().len()).collect();
    let reference: Vec<(f64, f64)> = d
        .reference
        .values(&all, "px")?
        .into_iter()
        .zip(d.reference.values(&all, "py")?)
        .collect();
    for &(x, y) in &reference {
        let _ = writeln!(csv, "reference,{x},{y}");
    }
    p.lines
        .push(Line::new("reference", reference, RGBColor(0, 0, 0)).dashed());
    for run in d.runs() {
        let path = last_lap_path(d, seed, run)?;
        for &(x, y) in &path {
            let _ = writeln!(csv, "{run},{x},{y}");
        }
        p.lines.push(Line::new(run, path, run_color(run)));
    }
    // Predictions of the robust runs: the predicted path and the (px, py) ellipses scaled
    // by the margin's radius.
    let pr = &d.predictions;
    let mut predicted: Vec<Vec<(f64, f64)>> = Vec::new();
    for run in ["rnmpc", "rl-rnmpc-frozen"] {
        let rows = StudyData::rows_of(pr, seed, run)?;
        let step = pr.values(&rows, "step")?;
        let mut starts: Vec<f64> = step.clone();
        starts.dedup();
        for s in starts {
            let sel: Vec<usize> = rows
                .iter()
                .zip(&step)
                .filter(|(_, st)| **st == s)
                .map(|(&r, _)| r)
                .collect();
            let px = pr.values(&sel, "px")?;
            let py = pr.values(&sel, "py")?;
            let (sxx, sxy, syy, r2) = (
                pr.values(&sel, "s_xx")?,
                pr.values(&sel, "s_xy")?,
                pr.values(&sel, "s_yy")?,
                pr.values(&sel, "r2")?,
            );
            let path: Vec<(f64, f64)> = px.iter().copied().zip(py.iter().copied()).collect();
            predicted.push(path.clone());
            for (i, &(x, y)) in path.iter().enumerate() {
                let _ = writeln!(csv, "prediction_{run}_{s}_{i},{x},{y}");
            }
            p.lines
                .push(Line::unlabelled(path, run_color(run)).dashed().markers());
            for k in (1..sel.len()).step_by(3) {
                let e = ellipse(
                    (px[k], py[k]),
                    [sxx[k], sxy[k], sxy[k], syy[k]],
                    r2[k].max(0.0).sqrt(),
                );
                for &(x, y) in &e {
                    let _ = writeln!(csv, "ellipse_{run}_{s}_{k},{x},{y}");
                }
                p.shapes.push(Shape {
                    points: e,
                    color: run_color(run),
                    alpha: 0.15,
                    outline: true,
                });
            }
        }
    }
    // A zoom on the predicted path that comes closest to an obstacle.
    let mut best: Option<(f64, usize, usize)> = None;
    for (i, path) in predicted.iter().enumerate() {
        for r in 0..o.rows().len() {
            let (cx, cy, ax, ay) = (o.num(r, 0), o.num(r, 1), o.num(r, 2), o.num(r, 3));
            for &(x, y) in path {
                let q = ((x - cx) / ax).powi(2) + ((y - cy) / ay).powi(2);
                if best.is_none_or(|b| q < b.0) {
                    best = Some((q, i, r));
                }
            }
        }
    }
    let mut panels = vec![p.clone()];
    let mut grid = (1, 1);
    let mut size = (1000, 760);
    if let Some((_, i, r)) = best {
        let (cx, cy, ax, ay) = (o.num(r, 0), o.num(r, 1), o.num(r, 2), o.num(r, 3));
        let (mut x0, mut x1, mut y0, mut y1) = (cx - ax, cx + ax, cy - ay, cy + ay);
        for &(x, y) in &predicted[i] {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let pad = 0.15 * (x1 - x0).max(y1 - y0);
        let mut zoom = p;
        zoom.title = format!("zoom: predictions passing obstacle {}", r + 1);
        zoom.view = Some(((x0 - pad, x1 + pad), (y0 - pad, y1 + pad)));
        panels.push(zoom);
        grid = (1, 2);
        size = (1600, 700);
    }
    Ok(Figure {
        name: "traj".into(),
        size,
        grid,
        panels,
        csv,
    })
}

/// Mean over seeds per lap, with the min-max band when there are several seeds.
fn across_seeds(
    panel: &mut Panel,
    csv: &mut String,
    run: &str,
    series: &[Vec<f64>],
) -> Result<(), String> {
    let laps = series.iter().map(Vec::len).min().unwrap_or(0);
    let mut mean = Vec::new();
    let (mut lo, mut hi) = (Vec::new(), Vec::new());
    for l in 0..laps {
        let v: Vec<f64> = series.iter().map(|s| s[l]).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let (a, b) = (quantile(&v, 0.0), quantile(&v, 1.0));
        let _ = writeln!(csv, "{run},{},{m},{a},{b}", l + 1);
        mean.push(((l + 1) as f64, m));
        lo.push(((l + 1) as f64, a));
        hi.push(((l + 1) as f64, b));
    }
    if series.len() > 1 && laps > 0 {
        let mut band = lo;
        band.extend(hi.into_iter().rev());
        panel.shapes.push(Shape {
            points: band,
            color: run_color(run),
            alpha: 0.2,
            outline: false,
        });
    }
    panel
        .lines
        .push(Line::new(run, mean, run_color(run)).markers());
    Ok(())
}

/// Fig. J.
fn cost(d: &StudyData) -> Result<Figure, String> {
    let title = if d.seeds.len() > 1 {
        format!(
            "closed-loop cost J per lap (mean and range over {} seeds)",
            d.seeds.len()
        )
    } else {
        "closed-loop cost J per lap".to_string()
    };
    let mut p = Panel::new(title, "lap", "J");
    let mut csv = String::from("run,lap,mean,min,max\n");
    for run in d.runs() {
        across_seeds(&mut p, &mut csv, run, &d.per_lap(run, "cost")?)?;
    }
    Ok(Figure {
        name: "cost".into(),
        size: (900, 520),
        grid: (1, 1),
        panels: vec![p],
        csv,
    })
}

/// The learner's parameter trajectories of the first seed: `(update, theta)` rows, the
/// initial theta as update 0.
fn theta_history(d: &StudyData) -> Result<(Vec<f64>, Vec<Vec<f64>>), String> {
    let u = &d.updates;
    let rows = d.update_rows(d.first_seed(), &d.default_method())?;
    let names = d.theta_names()?;
    let initial: Vec<f64> = (0..d.theta.rows().len())
        .map(|r| d.theta.num(r, 2))
        .collect();
    let mut updates = vec![0.0];
    let mut thetas = vec![initial];
    let cols: Vec<usize> = names
        .iter()
        .map(|n| u.column(n))
        .collect::<Result<_, _>>()?;
    let cu = u.column("update")?;
    for &r in &rows {
        updates.push(u.num(r, cu) + 1.0);
        thetas.push(cols.iter().map(|&c| u.num(r, c)).collect());
    }
    Ok((updates, thetas))
}

fn history_csv(names: &[String], idx: &[usize], updates: &[f64], thetas: &[Vec<f64>]) -> String {
    let mut csv = String::from("update");
    for &i in idx {
        let _ = write!(csv, ",{}", names[i]);
    }
    csv.push('\n');
    for (u, t) in updates.iter().zip(thetas) {
        let _ = write!(csv, "{u}");
        for &i in idx {
            let _ = write!(csv, ",{}", t[i]);
        }
        csv.push('\n');
    }
    csv
}

fn entry_lines(
    panel: &mut Panel,
    names: &[String],
    idx: &[usize],
    updates: &[f64],
    thetas: &[Vec<f64>],
    colors: impl Fn(usize) -> RGBColor,
    label: bool,
) {
    for (j, &i) in idx.iter().enumerate() {
        let pts = updates
            .iter()
            .zip(thetas)
            .map(|(&u, t)| (u, t[i]))
            .collect();
        panel.lines.push(if label {
            Line::new(names[i].clone(), pts, colors(j))
        } else {
            Line::unlabelled(pts, colors(j))
        });
    }
}

fn indices(names: &[String], prefix: &str) -> Vec<usize> {
    (0..names.len())
        .filter(|&i| names[i].starts_with(prefix))
        .collect()
}

/// A panel with one line per entry of theta whose name starts with `prefix`, against
/// the updates; also returns the history's CSV and the update numbers.
fn entries_panel(
    d: &StudyData,
    prefix: &str,
    title: &str,
) -> Result<(Panel, String, Vec<f64>), String> {
    let (updates, thetas) = theta_history(d)?;
    let names = d.theta_names()?;
    let idx = indices(&names, prefix);
    let mut p = Panel::new(title, "update", "value");
    entry_lines(
        &mut p,
        &names,
        &idx,
        &updates,
        &thetas,
        |j| PALETTE[j % 9],
        true,
    );
    let csv = history_csv(&names, &idx, &updates, &thetas);
    Ok((p, csv, updates))
}

/// Fig. M.
fn m(d: &StudyData) -> Result<Figure, String> {
    let (p, csv, _) = entries_panel(d, "M_", "M (row-major entries) against the updates")?;
    Ok(Figure {
        name: "m".into(),
        size: (900, 520),
        grid: (1, 1),
        csv,
        panels: vec![p],
    })
}

/// Fig. dbar: the three components against the updates (one line per stage), and the
/// final values per stage.
fn dbar(d: &StudyData) -> Result<Figure, String> {
    let (updates, thetas) = theta_history(d)?;
    let names = d.theta_names()?;
    let idx = indices(&names, "dbar_");
    let n = d.horizon()?;
    let mut panels = Vec::new();
    for (c, comp) in ["d_a (speed)", "d_b (heading via speed)", "d_c (heading)"]
        .iter()
        .enumerate()
    {
        let mut p = Panel::new(
            format!(
                "dbar_k, component {comp}: stages 0 (blue) to {} (red)",
                n - 1
            ),
            "update",
            "value",
        );
        let comp_idx: Vec<usize> = idx
            .iter()
            .copied()
            .filter(|&i| names[i].ends_with(&format!("_{c}")))
            .collect();
        entry_lines(
            &mut p,
            &names,
            &comp_idx,
            &updates,
            &thetas,
            |j| ramp(j, n),
            false,
        );
        panels.push(p);
    }
    let mut p = Panel::new("dbar_k per stage after the last update", "stage k", "value");
    if let Some(last) = thetas.last() {
        for c in 0..3 {
            let pts = (0..n)
                .filter_map(|k| {
                    names
                        .iter()
                        .position(|x| *x == format!("dbar_{k}_{c}"))
                        .map(|i| (k as f64, last[i]))
                })
                .collect();
            p.lines
                .push(Line::new(["d_a", "d_b", "d_c"][c], pts, PALETTE[c]).markers());
        }
    }
    panels.push(p);
    Ok(Figure {
        name: "dbar".into(),
        size: (1200, 800),
        grid: (2, 2),
        csv: history_csv(&names, &idx, &updates, &thetas),
        panels,
    })
}

/// Fig. sigma.
fn sigma(d: &StudyData) -> Result<Figure, String> {
    let (updates, thetas) = theta_history(d)?;
    let names = d.theta_names()?;
    let idx = indices(&names, "sigma_");
    let n = idx.len();
    let mut a = Panel::new(
        format!("sigma_k: stages 1 (blue) to {n} (red)"),
        "update",
        "sigma_k",
    );
    entry_lines(
        &mut a,
        &names,
        &idx,
        &updates,
        &thetas,
        |j| ramp(j, n),
        false,
    );
    let mut b = Panel::new("sigma_k per stage", "stage k", "sigma_k");
    let picks = [0, thetas.len() / 2, thetas.len() - 1];
    for (j, &t) in picks.iter().enumerate() {
        if j > 0 && t == picks[j - 1] {
            continue;
        }
        let pts = idx
            .iter()
            .enumerate()
            .map(|(k, &i)| ((k + 1) as f64, thetas[t][i]))
            .collect();
        b.lines
            .push(Line::new(format!("after update {}", updates[t]), pts, PALETTE[j]).markers());
    }
    Ok(Figure {
        name: "sigma".into(),
        size: (1200, 480),
        grid: (1, 2),
        csv: history_csv(&names, &idx, &updates, &thetas),
        panels: vec![a, b],
    })
}

/// Lambda against the updates, with the plant's values (`d_b` and `d_c` are the same
/// `d2` in the plant: their covariance is `std_d2^2`).
fn lambda(d: &StudyData) -> Result<Figure, String> {
    let (mut p, mut csv, updates) = entries_panel(
        d,
        "Lambda_",
        "Lambda against the updates (dashed: the plant's covariance of (d1, d2, d2))",
    )?;
    let names = d.theta_names()?;
    let idx = indices(&names, "Lambda_");
    let (s1, s2) = (
        d.meta_num("std_d1").unwrap_or(f64::NAN),
        d.meta_num("std_d2").unwrap_or(f64::NAN),
    );
    let plant = |name: &str| match name {
        "Lambda_0_0" => s1 * s1,
        "Lambda_1_1" | "Lambda_2_2" | "Lambda_1_2" => s2 * s2,
        _ => 0.0,
    };
    let (u0, u1) = (
        updates.first().copied().unwrap_or(0.0),
        updates.last().copied().unwrap_or(1.0),
    );
    let _ = write!(csv, "plant");
    for (j, &i) in idx.iter().enumerate() {
        let v = plant(&names[i]);
        let _ = write!(csv, ",{v}");
        p.lines
            .push(Line::unlabelled(vec![(u0, v), (u1, v)], PALETTE[j % 9]).dashed());
    }
    csv.push('\n');
    Ok(Figure {
        name: "lambda".into(),
        size: (900, 520),
        grid: (1, 1),
        csv,
        panels: vec![p],
    })
}

/// Violations and minimum clearance per lap.
fn violations(d: &StudyData) -> Result<Figure, String> {
    let mut a = Panel::new(
        "steps inside an obstacle per lap (mean over seeds)",
        "lap",
        "violating steps",
    );
    let mut b = Panel::new(
        "minimum clearance per lap (mean over seeds)",
        "lap",
        "min clearance",
    );
    let mut csv = String::from("quantity,run,lap,mean,min,max\n");
    for run in d.runs() {
        let mut c = String::new();
        across_seeds(&mut a, &mut c, run, &d.per_lap(run, "violation_steps")?)?;
        for l in c.lines() {
            let _ = writeln!(csv, "violation_steps,{l}");
        }
        let mut c = String::new();
        across_seeds(&mut b, &mut c, run, &d.per_lap(run, "min_clearance")?)?;
        for l in c.lines() {
            let _ = writeln!(csv, "min_clearance,{l}");
        }
    }
    b.lines
        .push(Line::unlabelled(zero_line(&b), RGBColor(0, 0, 0)).dashed());
    Ok(Figure {
        name: "violations".into(),
        size: (1200, 480),
        grid: (1, 2),
        csv,
        panels: vec![a, b],
    })
}

fn zero_line(p: &Panel) -> Vec<(f64, f64)> {
    let ((x0, x1), _) = p.range();
    vec![(x0, 0.0), (x1, 0.0)]
}

/// TD error and the conditioning of `A` per update.
fn td(d: &StudyData) -> Result<Figure, String> {
    let u = &d.updates;
    let method = d.default_method();
    let mut a = Panel::new(
        format!(
            "TD error per update ({method}{})",
            if method == "dpg" {
                ": the critic's RMS"
            } else {
                ""
            }
        ),
        "update",
        "TD error",
    );
    let mut b = Panel::new(
        if method == "dpg" {
            "conditioning of the critic's system per update"
        } else {
            "conditioning of A (sigma_max / sigma_min) per update"
        },
        "update",
        "condition number",
    );
    b.log_y = true;
    let mut csv = String::from("seed,update,mean_td,rms_td,condition,rank\n");
    for (j, seed) in d.seeds.iter().enumerate() {
        let rows = d.update_rows(seed, &method)?;
        let up = u.values(&rows, "update")?;
        let (mean, rms, cond, rank) = (
            u.values(&rows, "mean_td")?,
            u.values(&rows, "rms_td")?,
            u.values(&rows, "condition")?,
            u.values(&rows, "rank")?,
        );
        for i in 0..rows.len() {
            let _ = writeln!(
                csv,
                "{seed},{},{},{},{},{}",
                up[i], mean[i], rms[i], cond[i], rank[i]
            );
        }
        let pts = |v: &[f64]| up.iter().map(|&x| x + 1.0).zip(v.iter().copied()).collect();
        let tag = if d.seeds.len() > 1 {
            format!(" (seed {seed})")
        } else {
            String::new()
        };
        a.lines
            .push(Line::new(format!("mean TD{tag}"), pts(&mean), PALETTE[(2 * j) % 9]).markers());
        a.lines
            .push(Line::new(format!("RMS TD{tag}"), pts(&rms), PALETTE[(2 * j + 1) % 9]).markers());
        b.lines
            .push(Line::new(format!("condition{tag}"), pts(&cond), PALETTE[j % 9]).markers());
    }
    a.lines
        .push(Line::unlabelled(zero_line(&a), RGBColor(0, 0, 0)).dashed());
    Ok(Figure {
        name: "td".into(),
        size: (1200, 480),
        grid: (1, 2),
        csv,
        panels: vec![a, b],
    })
}

/// Per-lap solver statistics of every run: the median step time and the steps whose
/// policy solve failed.
fn solver(d: &StudyData) -> Result<Figure, String> {
    let s = &d.steps;
    let mut a = Panel::new(
        "time per step, median per lap (learning runs: with sensitivities and updates)",
        "lap",
        "time [ms]",
    );
    a.log_y = true;
    let mut b = Panel::new(
        "steps whose policy solve failed (fallback input), per lap",
        "lap",
        "steps",
    );
    let mut csv = String::from("seed,run,lap,time_median_ms,time_p90_ms,failed_steps\n");
    let seed = d.first_seed();
    for run in d.runs() {
        let rows = StudyData::rows_of(s, seed, run)?;
        let (lap, time, ok) = (
            s.values(&rows, "lap")?,
            s.values(&rows, "step_time_s")?,
            s.values(&rows, "solved")?,
        );
        let laps = lap.iter().copied().fold(-1.0, f64::max) as i64 + 1;
        let (mut med, mut fails) = (Vec::new(), Vec::new());
        for l in 0..laps {
            let sel: Vec<usize> = (0..rows.len()).filter(|&i| lap[i] == l as f64).collect();
            let t: Vec<f64> = sel.iter().map(|&i| time[i] * 1e3).collect();
            let f = sel.iter().filter(|&&i| ok[i] == 0.0).count();
            let (m, p90) = (quantile(&t, 0.5), quantile(&t, 0.9));
            let _ = writeln!(csv, "{seed},{run},{},{m},{p90},{f}", l + 1);
            med.push(((l + 1) as f64, m));
            fails.push(((l + 1) as f64, f as f64));
        }
        a.lines.push(Line::new(run, med, run_color(run)).markers());
        b.lines
            .push(Line::new(run, fails, run_color(run)).markers());
    }
    Ok(Figure {
        name: "solver".into(),
        size: (1200, 480),
        grid: (1, 2),
        csv,
        panels: vec![a, b],
    })
}

/// The held-out evaluation: each candidate's paired change of the mean J per lap against
/// the unlearned robust NMPC, with its 95 % interval.
fn evaluation(d: &StudyData) -> Result<Figure, String> {
    let Some(e) = &d.evaluation else {
        return Err("no evaluation.csv: the study ran without a held-out evaluation".into());
    };
    let rows = e.select(e.column("reference")?, "rnmpc");
    let names: Vec<String> = {
        let c = e.column("candidate")?;
        rows.iter().map(|&r| e.rows()[r][c].clone()).collect()
    };
    let (mean, lo, hi, viol) = (
        e.values(&rows, "change")?,
        e.values(&rows, "change_lower")?,
        e.values(&rows, "change_upper")?,
        e.values(&rows, "violating_steps")?,
    );
    let mut p = Panel::new(
        format!(
            "change of the mean J per lap against rnmpc on {} held-out seeds (95 % interval)",
            d.meta
                .get("eval_seeds")
                .map_or(0, |s| s.split_whitespace().count())
        ),
        "candidate",
        "change in J per lap",
    );
    p.x_names = names.clone();
    let mut csv = String::from("index,candidate,change,lower,upper,violating_steps\n");
    for i in 0..rows.len() {
        let x = i as f64;
        let _ = writeln!(
            csv,
            "{i},{},{},{},{},{}",
            names[i], mean[i], lo[i], hi[i], viol[i]
        );
        let color = if names[i].starts_with("lstdq@") {
            run_color("rl-rnmpc")
        } else if names[i].starts_with("dpg@") {
            run_color("rl-dpg")
        } else if names[i] == "nmpc" || names[i] == "rnmpc" {
            run_color(&names[i])
        } else {
            RGBColor(127, 127, 127)
        };
        if lo[i].is_finite() && hi[i].is_finite() {
            p.lines
                .push(Line::unlabelled(vec![(x, lo[i]), (x, hi[i])], color));
        }
        p.lines
            .push(Line::unlabelled(vec![(x, mean[i])], color).markers());
    }
    p.lines.push(
        Line::unlabelled(
            vec![(-0.5, 0.0), (rows.len() as f64 - 0.5, 0.0)],
            RGBColor(0, 0, 0),
        )
        .dashed(),
    );
    Ok(Figure {
        name: "evaluation".into(),
        size: (160 + 110 * rows.len() as u32, 560),
        grid: (1, 1),
        panels: vec![p],
        csv,
    })
}

/// Builds figure `name`.
pub fn build(name: &str, d: &StudyData) -> Result<Figure, String> {
    match name {
        "traj" => traj(d),
        "cost" => cost(d),
        "m" => m(d),
        "dbar" => dbar(d),
        "sigma" => sigma(d),
        "lambda" => lambda(d),
        "violations" => violations(d),
        "td" => td(d),
        "solver" => solver(d),
        "evaluation" => evaluation(d),
        other => Err(format!(
            "unknown figure `{other}` (known: {})",
            FIGURES.join(", ")
        )),
    }
}
