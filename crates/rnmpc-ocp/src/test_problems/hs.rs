//! Problems of the Hock-Schittkowski collection.
//!
//! W. Hock and K. Schittkowski, *Test Examples for Nonlinear Programming Codes*, Lecture
//! Notes in Economics and Mathematical Systems 187, Springer, 1981 (and K. Schittkowski,
//! *More Test Examples for Nonlinear Programming Codes*, LNEMS 282, Springer, 1987).
//!
//! Each problem is written in the book's form with inequalities `c(x) >= 0` stated as
//! `0 <= g(x) <= inf`, equalities as `g(x) = 0`, and the book's variable bounds, starting
//! point and optimal value `f*`. Where the book prints the solution to 7 digits, `x*`
//! here is that point refined to double precision by a local solve of the same problem
//! (the printed digits leave constraint residuals up to `1e-4` on some problems); every
//! stored `x*` is within the book's printed digits, and `f(x*)` agrees with the
//! published `f*` to better than `1e-6` relative.

use super::ad::{AdProblem, Scalar, c};

const INF: f64 = f64::INFINITY;

/// Data of a Hock-Schittkowski problem beyond its formulas: the published optimum.
pub trait HockSchittkowski: AdProblem {
    /// The problem's name, e.g. `"HS071"`.
    const NAME: &'static str;
    /// One line saying the problem's type, e.g. `"nonconvex, 1 inequality + 1 equality, bounds"`.
    const KIND: &'static str;
    /// The published optimal objective value `f*`.
    fn f_opt() -> f64;
    /// A published optimal point `x*` (refined to double precision), where there is one.
    fn x_opt() -> Option<Vec<f64>>;
    /// Objective values of other local minima (or stationary points a local method ends
    /// at) from the published start, known to exist; empty for most problems.
    fn other_local_minima() -> Vec<f64> {
        Vec::new()
    }
}

macro_rules! hs_problem {
    (
        $ty:ident, $name:literal, $kind:literal,
        n = $n:literal, m = $m:literal,
        x_l = $xl:expr, x_u = $xu:expr, g_l = $gl:expr, g_u = $gu:expr,
        x0 = $x0:expr,
        f_opt = $fopt:expr, x_opt = $xopt:expr,
        objective = |$x:ident| $obj:expr,
        constraints = |$xc:ident, $g:ident| $cons:block
        $(, other_local = $other:expr)?
    ) => {
        #[doc = concat!($name, ": ", $kind, ".")]
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct $ty;

        impl AdProblem for $ty {
            fn name(&self) -> &str {
                $name
            }
            fn n(&self) -> usize {
                $n
            }
            fn m(&self) -> usize {
                $m
            }
            fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
                let xl: [f64; $n] = $xl;
                let xu: [f64; $n] = $xu;
                let gl: [f64; $m] = $gl;
                let gu: [f64; $m] = $gu;
                x_l.copy_from_slice(&xl);
                x_u.copy_from_slice(&xu);
                g_l.copy_from_slice(&gl);
                g_u.copy_from_slice(&gu);
            }
            fn x0(&self, x: &mut [f64]) {
                let v: [f64; $n] = $x0;
                x.copy_from_slice(&v);
            }
            #[allow(clippy::neg_multiply, clippy::precedence)]
            fn objective<S: Scalar>(&self, $x: &[S]) -> S {
                $obj
            }
            #[allow(clippy::neg_multiply, clippy::precedence)]
            fn constraints<S: Scalar>(&self, $xc: &[S], $g: &mut [S]) $cons
        }

        impl HockSchittkowski for $ty {
            const NAME: &'static str = $name;
            const KIND: &'static str = $kind;
            fn f_opt() -> f64 {
                $fopt
            }
            fn x_opt() -> Option<Vec<f64>> {
                $xopt
            }
            $(fn other_local_minima() -> Vec<f64> {
                $other
            })?
        }
    };
}

/// `100 (x2 - x1^2)^2 + (1 - x1)^2`, the objective of HS001, HS002, HS015-HS017, HS020.
fn rosenbrock<S: Scalar>(x: &[S]) -> S {
    (x[1] - x[0] * x[0]).powi(2) * 100.0 + (c::<S>(1.0) - x[0]).powi(2)
}

hs_problem!(
    Hs001,
    "HS001",
    "Rosenbrock, 1 lower bound (inactive), unconstrained minimum",
    n = 2,
    m = 0,
    x_l = [-INF, -1.5],
    x_u = [INF, INF],
    g_l = [],
    g_u = [],
    x0 = [-2.0, 1.0],
    f_opt = 0.0,
    x_opt = Some(vec![1.0, 1.0]),
    objective = |x| rosenbrock(x),
    constraints = |_x, _g| {}
);

hs_problem!(
    Hs002,
    "HS002",
    "Rosenbrock, 1 active lower bound",
    n = 2,
    m = 0,
    x_l = [-INF, 1.5],
    x_u = [INF, INF],
    g_l = [],
    g_u = [],
    x0 = [-2.0, 1.0],
    // x1* is the largest root of 400 x^3 - 598 x - 2 = 0.
    f_opt = 0.0504261879,
    x_opt = Some(vec![1.224370748736352, 1.5]),
    objective = |x| rosenbrock(x),
    constraints = |_x, _g| {},
    other_local = vec![4.941229317989327]
);

hs_problem!(
    Hs003,
    "HS003",
    "quadratic, 1 active lower bound",
    n = 2,
    m = 0,
    x_l = [-INF, 0.0],
    x_u = [INF, INF],
    g_l = [],
    g_u = [],
    x0 = [10.0, 1.0],
    f_opt = 0.0,
    x_opt = Some(vec![0.0, 0.0]),
    objective = |x| x[1] + (x[1] - x[0]).powi(2) * 1e-5,
    constraints = |_x, _g| {}
);

hs_problem!(
    Hs004,
    "HS004",
    "cubic, 2 active lower bounds",
    n = 2,
    m = 0,
    x_l = [1.0, 0.0],
    x_u = [INF, INF],
    g_l = [],
    g_u = [],
    x0 = [1.125, 0.125],
    f_opt = 8.0 / 3.0,
    x_opt = Some(vec![1.0, 0.0]),
    objective = |x| (x[0] + 1.0).powi(3) / 3.0 + x[1],
    constraints = |_x, _g| {}
);

hs_problem!(
    Hs005,
    "HS005",
    "nonconvex (sine), box bounds, interior minimum",
    n = 2,
    m = 0,
    x_l = [-1.5, -3.0],
    x_u = [4.0, 3.0],
    g_l = [],
    g_u = [],
    x0 = [0.0, 0.0],
    f_opt = -0.5 * 3f64.sqrt() - std::f64::consts::PI / 3.0,
    x_opt = Some(vec![
        0.5 - std::f64::consts::PI / 3.0,
        -0.5 - std::f64::consts::PI / 3.0
    ]),
    objective = |x| (x[0] + x[1]).sin() + (x[0] - x[1]).powi(2) - x[0] * 1.5 + x[1] * 2.5 + 1.0,
    constraints = |_x, _g| {}
);

hs_problem!(
    Hs006,
    "HS006",
    "quadratic objective, 1 nonlinear equality",
    n = 2,
    m = 1,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [-1.2, 1.0],
    f_opt = 0.0,
    x_opt = Some(vec![1.0, 1.0]),
    objective = |x| (c::<S>(1.0) - x[0]).powi(2),
    constraints = |x, g| {
        g[0] = (x[1] - x[0] * x[0]) * 10.0;
    }
);

hs_problem!(
    Hs007,
    "HS007",
    "nonconvex (log), 1 nonlinear equality",
    n = 2,
    m = 1,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [2.0, 2.0],
    f_opt = -(3f64.sqrt()),
    x_opt = Some(vec![0.0, 3f64.sqrt()]),
    objective = |x| (x[0] * x[0] + 1.0).ln() - x[1],
    constraints = |x, g| {
        g[0] = (x[0] * x[0] + 1.0).powi(2) + x[1] * x[1] - 4.0;
    }
);

hs_problem!(
    Hs008,
    "HS008",
    "constant objective, 2 nonlinear equalities (feasibility problem, 4 solutions)",
    n = 2,
    m = 2,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [2.0, 1.0],
    f_opt = -1.0,
    x_opt = {
        let a = ((25.0 + 301f64.sqrt()) / 2.0).sqrt();
        Some(vec![a, 9.0 / a])
    },
    objective = |x| x[0] * 0.0 - 1.0,
    constraints = |x, g| {
        g[0] = x[0] * x[0] + x[1] * x[1] - 25.0;
        g[1] = x[0] * x[1] - 9.0;
    }
);

hs_problem!(
    Hs009,
    "HS009",
    "nonconvex (trigonometric), 1 linear equality, infinitely many minima",
    n = 2,
    m = 1,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [0.0, 0.0],
    f_opt = -0.5,
    x_opt = Some(vec![-3.0, -4.0]),
    objective = |x| (x[0] * (std::f64::consts::PI / 12.0)).sin()
        * (x[1] * (std::f64::consts::PI / 16.0)).cos(),
    constraints = |x, g| {
        g[0] = x[0] * 4.0 - x[1] * 3.0;
    }
);

hs_problem!(
    Hs010,
    "HS010",
    "linear objective, 1 nonlinear (convex) inequality",
    n = 2,
    m = 1,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0],
    g_u = [INF],
    x0 = [-10.0, 10.0],
    f_opt = -1.0,
    x_opt = Some(vec![0.0, 1.0]),
    objective = |x| x[0] - x[1],
    constraints = |x, g| {
        g[0] = x[0] * x[0] * -3.0 + x[0] * x[1] * 2.0 - x[1] * x[1] + 1.0;
    }
);

hs_problem!(
    Hs011,
    "HS011",
    "quadratic objective, 1 nonlinear inequality",
    n = 2,
    m = 1,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0],
    g_u = [INF],
    x0 = [4.9, 0.1],
    f_opt = -8.498464223,
    x_opt = {
        let a = 7.5 * 6f64.sqrt() + 338.5f64.sqrt();
        let t = a.cbrt();
        Some(vec![
            (t - 1.0 / t) / 6f64.sqrt(),
            (t * t - 2.0 + 1.0 / (t * t)) / 6.0,
        ])
    },
    objective = |x| (x[0] - 5.0).powi(2) + x[1] * x[1] - 25.0,
    constraints = |x, g| {
        g[0] = x[1] - x[0] * x[0];
    }
);

hs_problem!(
    Hs012,
    "HS012",
    "convex quadratic objective, 1 nonlinear (convex) inequality",
    n = 2,
    m = 1,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0],
    g_u = [INF],
    x0 = [0.0, 0.0],
    f_opt = -30.0,
    x_opt = Some(vec![2.0, 3.0]),
    objective = |x| x[0] * x[0] * 0.5 + x[1] * x[1] - x[0] * x[1] - x[0] * 7.0 - x[1] * 7.0,
    constraints = |x, g| {
        g[0] = c::<S>(25.0) - x[0] * x[0] * 4.0 - x[1] * x[1];
    }
);

hs_problem!(
    Hs014,
    "HS014",
    "convex quadratic objective, 1 linear equality + 1 nonlinear inequality",
    n = 2,
    m = 2,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0, 0.0],
    g_u = [0.0, INF],
    x0 = [2.0, 2.0],
    f_opt = 9.0 - 23.0 * 7f64.sqrt() / 8.0,
    x_opt = Some(vec![(7f64.sqrt() - 1.0) / 2.0, (7f64.sqrt() + 1.0) / 4.0]),
    objective = |x| (x[0] - 2.0).powi(2) + (x[1] - 1.0).powi(2),
    constraints = |x, g| {
        g[0] = x[0] - x[1] * 2.0 + 1.0;
        g[1] = c::<S>(1.0) - x[0] * x[0] / 4.0 - x[1] * x[1];
    }
);

hs_problem!(
    Hs015,
    "HS015",
    "Rosenbrock, 2 nonlinear inequalities, 1 upper bound",
    n = 2,
    m = 2,
    x_l = [-INF; 2],
    x_u = [0.5, INF],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [-2.0, 1.0],
    f_opt = 306.5,
    x_opt = Some(vec![0.5, 2.0]),
    objective = |x| rosenbrock(x),
    constraints = |x, g| {
        g[0] = x[0] * x[1] - 1.0;
        g[1] = x[0] + x[1] * x[1];
    }
);

hs_problem!(
    Hs016,
    "HS016",
    "Rosenbrock, 2 nonlinear inequalities, bounds (start outside the box)",
    n = 2,
    m = 2,
    x_l = [-0.5, -INF],
    x_u = [0.5, 1.0],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [-2.0, 1.0],
    f_opt = 0.25,
    x_opt = Some(vec![0.5, 0.25]),
    objective = |x| rosenbrock(x),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * x[1];
        g[1] = x[0] * x[0] + x[1];
    },
    other_local = vec![23.144660940672622]
);

hs_problem!(
    Hs017,
    "HS017",
    "Rosenbrock, 2 nonlinear inequalities, bounds",
    n = 2,
    m = 2,
    x_l = [-0.5, -INF],
    x_u = [0.5, 1.0],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [-2.0, 1.0],
    f_opt = 1.0,
    x_opt = Some(vec![0.0, 0.0]),
    objective = |x| rosenbrock(x),
    constraints = |x, g| {
        g[0] = x[1] * x[1] - x[0];
        g[1] = x[0] * x[0] - x[1];
    }
);

hs_problem!(
    Hs018,
    "HS018",
    "convex quadratic objective, 2 nonconvex inequalities, bounds",
    n = 2,
    m = 2,
    x_l = [2.0, 0.0],
    x_u = [50.0, 50.0],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [2.0, 2.0],
    f_opt = 5.0,
    x_opt = Some(vec![250f64.sqrt(), 2.5f64.sqrt()]),
    objective = |x| x[0] * x[0] * 0.01 + x[1] * x[1],
    constraints = |x, g| {
        g[0] = x[0] * x[1] - 25.0;
        g[1] = x[0] * x[0] + x[1] * x[1] - 25.0;
    }
);

hs_problem!(
    Hs019,
    "HS019",
    "cubic objective, 2 nonlinear inequalities (one nonconvex), bounds",
    n = 2,
    m = 2,
    x_l = [13.0, 0.0],
    x_u = [100.0, 100.0],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [20.1, 5.84],
    f_opt = -6961.81381,
    x_opt = Some(vec![14.095, 5.0 - 17.280975f64.sqrt()]),
    objective = |x| (x[0] - 10.0).powi(3) + (x[1] - 20.0).powi(3),
    constraints = |x, g| {
        g[0] = (x[0] - 5.0).powi(2) + (x[1] - 5.0).powi(2) - 100.0;
        g[1] = c::<S>(82.81) - (x[1] - 5.0).powi(2) - (x[0] - 6.0).powi(2);
    }
);

hs_problem!(
    Hs020,
    "HS020",
    "Rosenbrock, 3 nonlinear inequalities, bounds on x1",
    n = 2,
    m = 3,
    x_l = [-0.5, -INF],
    x_u = [0.5, INF],
    g_l = [0.0; 3],
    g_u = [INF; 3],
    x0 = [-2.0, 1.0],
    f_opt = 81.5 - 25.0 * 3f64.sqrt(),
    x_opt = Some(vec![0.5, 0.5 * 3f64.sqrt()]),
    objective = |x| rosenbrock(x),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * x[1];
        g[1] = x[0] * x[0] + x[1];
        g[2] = x[0] * x[0] + x[1] * x[1] - 1.0;
    },
    other_local = vec![40.19872981077807]
);

hs_problem!(
    Hs021,
    "HS021",
    "convex quadratic objective, 1 linear inequality, bounds",
    n = 2,
    m = 1,
    x_l = [2.0, -50.0],
    x_u = [50.0, 50.0],
    g_l = [0.0],
    g_u = [INF],
    x0 = [-1.0, -1.0],
    f_opt = -99.96,
    x_opt = Some(vec![2.0, 0.0]),
    objective = |x| x[0] * x[0] * 0.01 + x[1] * x[1] - 100.0,
    constraints = |x, g| {
        g[0] = x[0] * 10.0 - x[1] - 10.0;
    }
);

hs_problem!(
    Hs022,
    "HS022",
    "convex quadratic objective, 1 linear + 1 nonlinear inequality",
    n = 2,
    m = 2,
    x_l = [-INF; 2],
    x_u = [INF; 2],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [2.0, 2.0],
    f_opt = 1.0,
    x_opt = Some(vec![1.0, 1.0]),
    objective = |x| (x[0] - 2.0).powi(2) + (x[1] - 1.0).powi(2),
    constraints = |x, g| {
        g[0] = c::<S>(2.0) - x[0] - x[1];
        g[1] = x[1] - x[0] * x[0];
    }
);

hs_problem!(
    Hs023,
    "HS023",
    "convex quadratic objective, 1 linear + 4 nonlinear inequalities, bounds",
    n = 2,
    m = 5,
    x_l = [-50.0; 2],
    x_u = [50.0; 2],
    g_l = [0.0; 5],
    g_u = [INF; 5],
    x0 = [3.0, 1.0],
    f_opt = 2.0,
    x_opt = Some(vec![1.0, 1.0]),
    objective = |x| x[0] * x[0] + x[1] * x[1],
    constraints = |x, g| {
        g[0] = x[0] + x[1] - 1.0;
        g[1] = x[0] * x[0] + x[1] * x[1] - 1.0;
        g[2] = x[0] * x[0] * 9.0 + x[1] * x[1] - 9.0;
        g[3] = x[0] * x[0] - x[1];
        g[4] = x[1] * x[1] - x[0];
    }
);

hs_problem!(
    Hs024,
    "HS024",
    "nonconvex polynomial objective, 3 linear inequalities, bounds",
    n = 2,
    m = 3,
    x_l = [0.0; 2],
    x_u = [INF; 2],
    g_l = [0.0; 3],
    g_u = [INF; 3],
    x0 = [1.0, 0.5],
    f_opt = -1.0,
    x_opt = Some(vec![3.0, 3f64.sqrt()]),
    objective = |x| ((x[0] - 3.0).powi(2) - 9.0) * x[1].powi(3) / (27.0 * 3f64.sqrt()),
    constraints = |x, g| {
        let s3 = 3f64.sqrt();
        g[0] = x[0] / s3 - x[1];
        g[1] = x[0] + x[1] * s3;
        g[2] = c::<S>(6.0) - x[0] - x[1] * s3;
    }
);

hs_problem!(
    Hs026,
    "HS026",
    "polynomial objective, 1 nonlinear equality (singular at the solution)",
    n = 3,
    m = 1,
    x_l = [-INF; 3],
    x_u = [INF; 3],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [-2.6, 2.0, 2.0],
    f_opt = 0.0,
    x_opt = Some(vec![1.0, 1.0, 1.0]),
    objective = |x| (x[0] - x[1]).powi(2) + (x[1] - x[2]).powi(4),
    constraints = |x, g| {
        g[0] = (x[1] * x[1] + 1.0) * x[0] + x[2].powi(4) - 3.0;
    }
);

hs_problem!(
    Hs027,
    "HS027",
    "nonconvex quartic objective, 1 nonlinear equality",
    n = 3,
    m = 1,
    x_l = [-INF; 3],
    x_u = [INF; 3],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [2.0, 2.0, 2.0],
    f_opt = 0.04,
    x_opt = Some(vec![-1.0, 1.0, 0.0]),
    objective = |x| (x[0] - 1.0).powi(2) * 0.01 + (x[1] - x[0] * x[0]).powi(2),
    constraints = |x, g| {
        g[0] = x[0] + x[2] * x[2] + 1.0;
    }
);

hs_problem!(
    Hs028,
    "HS028",
    "convex quadratic objective, 1 linear equality",
    n = 3,
    m = 1,
    x_l = [-INF; 3],
    x_u = [INF; 3],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [-4.0, 1.0, 1.0],
    f_opt = 0.0,
    x_opt = Some(vec![0.5, -0.5, 0.5]),
    objective = |x| (x[0] + x[1]).powi(2) + (x[1] + x[2]).powi(2),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * 2.0 + x[2] * 3.0 - 1.0;
    }
);

hs_problem!(
    Hs029,
    "HS029",
    "nonconvex cubic objective, 1 convex inequality",
    n = 3,
    m = 1,
    x_l = [-INF; 3],
    x_u = [INF; 3],
    g_l = [0.0],
    g_u = [INF],
    x0 = [1.0, 1.0, 1.0],
    f_opt = -16.0 * 2f64.sqrt(),
    x_opt = Some(vec![4.0, 2.0 * 2f64.sqrt(), 2.0]),
    objective = |x| -(x[0] * x[1] * x[2]),
    constraints = |x, g| {
        g[0] = c::<S>(48.0) - x[0] * x[0] - x[1] * x[1] * 2.0 - x[2] * x[2] * 4.0;
    }
);

hs_problem!(
    Hs030,
    "HS030",
    "convex quadratic objective, 1 nonconvex inequality, bounds",
    n = 3,
    m = 1,
    x_l = [1.0, -10.0, -10.0],
    x_u = [10.0; 3],
    g_l = [0.0],
    g_u = [INF],
    x0 = [1.0, 1.0, 1.0],
    f_opt = 1.0,
    x_opt = Some(vec![1.0, 0.0, 0.0]),
    objective = |x| x[0] * x[0] + x[1] * x[1] + x[2] * x[2],
    constraints = |x, g| {
        g[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
    }
);

hs_problem!(
    Hs031,
    "HS031",
    "convex quadratic objective, 1 nonconvex inequality, bounds",
    n = 3,
    m = 1,
    x_l = [-10.0, 1.0, -10.0],
    x_u = [10.0, 10.0, 1.0],
    g_l = [0.0],
    g_u = [INF],
    x0 = [1.0, 1.0, 1.0],
    f_opt = 6.0,
    x_opt = Some(vec![1.0 / 3f64.sqrt(), 3f64.sqrt(), 0.0]),
    objective = |x| x[0] * x[0] * 9.0 + x[1] * x[1] + x[2] * x[2] * 9.0,
    constraints = |x, g| {
        g[0] = x[0] * x[1] - 1.0;
    }
);

hs_problem!(
    Hs032,
    "HS032",
    "convex quadratic objective, 1 nonlinear inequality + 1 linear equality, bounds",
    n = 3,
    m = 2,
    x_l = [0.0; 3],
    x_u = [INF; 3],
    g_l = [0.0, 0.0],
    g_u = [INF, 0.0],
    x0 = [0.1, 0.7, 0.2],
    f_opt = 1.0,
    x_opt = Some(vec![0.0, 0.0, 1.0]),
    objective = |x| (x[0] + x[1] * 3.0 + x[2]).powi(2) + (x[0] - x[1]).powi(2) * 4.0,
    constraints = |x, g| {
        g[0] = x[1] * 6.0 + x[2] * 4.0 - x[0].powi(3) - 3.0;
        g[1] = c::<S>(1.0) - x[0] - x[1] - x[2];
    }
);

hs_problem!(
    Hs033,
    "HS033",
    "nonconvex cubic objective, 2 nonconvex inequalities, bounds",
    n = 3,
    m = 2,
    x_l = [0.0; 3],
    x_u = [INF, INF, 5.0],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [0.0, 0.0, 3.0],
    f_opt = 2f64.sqrt() - 6.0,
    x_opt = Some(vec![0.0, 2f64.sqrt(), 2f64.sqrt()]),
    objective = |x| (x[0] - 1.0) * (x[0] - 2.0) * (x[0] - 3.0) + x[2],
    constraints = |x, g| {
        g[0] = x[2] * x[2] - x[1] * x[1] - x[0] * x[0];
        g[1] = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] - 4.0;
    }
);

hs_problem!(
    Hs034,
    "HS034",
    "linear objective, 2 exponential inequalities, bounds",
    n = 3,
    m = 2,
    x_l = [0.0; 3],
    x_u = [100.0, 100.0, 10.0],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [0.0, 1.05, 2.9],
    f_opt = -(10f64.ln().ln()),
    x_opt = Some(vec![10f64.ln().ln(), 10f64.ln(), 10.0]),
    objective = |x| -x[0],
    constraints = |x, g| {
        g[0] = x[1] - x[0].exp();
        g[1] = x[2] - x[1].exp();
    }
);

hs_problem!(
    Hs035,
    "HS035",
    "convex quadratic objective, 1 linear inequality, bounds (Beale)",
    n = 3,
    m = 1,
    x_l = [0.0; 3],
    x_u = [INF; 3],
    g_l = [0.0],
    g_u = [INF],
    x0 = [0.5, 0.5, 0.5],
    f_opt = 1.0 / 9.0,
    x_opt = Some(vec![4.0 / 3.0, 7.0 / 9.0, 4.0 / 9.0]),
    objective = |x| c::<S>(9.0) - x[0] * 8.0 - x[1] * 6.0 - x[2] * 4.0
        + x[0] * x[0] * 2.0
        + x[1] * x[1] * 2.0
        + x[2] * x[2]
        + x[0] * x[1] * 2.0
        + x[0] * x[2] * 2.0,
    constraints = |x, g| {
        g[0] = c::<S>(3.0) - x[0] - x[1] - x[2] * 2.0;
    }
);

hs_problem!(
    Hs036,
    "HS036",
    "nonconvex cubic objective, 1 linear inequality, bounds",
    n = 3,
    m = 1,
    x_l = [0.0; 3],
    x_u = [20.0, 11.0, 42.0],
    g_l = [0.0],
    g_u = [INF],
    x0 = [10.0, 10.0, 10.0],
    f_opt = -3300.0,
    x_opt = Some(vec![20.0, 11.0, 15.0]),
    objective = |x| -(x[0] * x[1] * x[2]),
    constraints = |x, g| {
        g[0] = c::<S>(72.0) - x[0] - x[1] * 2.0 - x[2] * 2.0;
    }
);

hs_problem!(
    Hs037,
    "HS037",
    "nonconvex cubic objective, 2 linear inequalities, bounds",
    n = 3,
    m = 2,
    x_l = [0.0; 3],
    x_u = [42.0; 3],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [10.0, 10.0, 10.0],
    f_opt = -3456.0,
    x_opt = Some(vec![24.0, 12.0, 12.0]),
    objective = |x| -(x[0] * x[1] * x[2]),
    constraints = |x, g| {
        g[0] = c::<S>(72.0) - x[0] - x[1] * 2.0 - x[2] * 2.0;
        g[1] = x[0] + x[1] * 2.0 + x[2] * 2.0;
    }
);

hs_problem!(
    Hs038,
    "HS038",
    "Colville 4 (quartic), box bounds, interior minimum",
    n = 4,
    m = 0,
    x_l = [-10.0; 4],
    x_u = [10.0; 4],
    g_l = [],
    g_u = [],
    x0 = [-3.0, -1.0, -3.0, -1.0],
    f_opt = 0.0,
    x_opt = Some(vec![1.0; 4]),
    objective = |x| (x[1] - x[0] * x[0]).powi(2) * 100.0
        + (c::<S>(1.0) - x[0]).powi(2)
        + (x[3] - x[2] * x[2]).powi(2) * 90.0
        + (c::<S>(1.0) - x[2]).powi(2)
        + ((x[1] - 1.0).powi(2) + (x[3] - 1.0).powi(2)) * 10.1
        + (x[1] - 1.0) * (x[3] - 1.0) * 19.8,
    constraints = |_x, _g| {}
);

hs_problem!(
    Hs039,
    "HS039",
    "linear objective, 2 nonlinear equalities",
    n = 4,
    m = 2,
    x_l = [-INF; 4],
    x_u = [INF; 4],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [2.0; 4],
    f_opt = -1.0,
    x_opt = Some(vec![1.0, 1.0, 0.0, 0.0]),
    objective = |x| -x[0],
    constraints = |x, g| {
        g[0] = x[1] - x[0].powi(3) - x[2] * x[2];
        g[1] = x[0] * x[0] - x[1] - x[3] * x[3];
    }
);

hs_problem!(
    Hs040,
    "HS040",
    "nonconvex quartic objective, 3 nonlinear equalities",
    n = 4,
    m = 3,
    x_l = [-INF; 4],
    x_u = [INF; 4],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [0.8; 4],
    f_opt = -0.25,
    x_opt = Some(vec![
        2f64.powf(-1.0 / 3.0),
        2f64.powf(-0.5),
        2f64.powf(-11.0 / 12.0),
        2f64.powf(-0.25)
    ]),
    objective = |x| -(x[0] * x[1] * x[2] * x[3]),
    constraints = |x, g| {
        g[0] = x[0].powi(3) + x[1] * x[1] - 1.0;
        g[1] = x[0] * x[0] * x[3] - x[2];
        g[2] = x[3] * x[3] - x[1];
    }
);

hs_problem!(
    Hs041,
    "HS041",
    "nonconvex cubic objective, 1 linear equality, bounds",
    n = 4,
    m = 1,
    x_l = [0.0; 4],
    x_u = [1.0, 1.0, 1.0, 2.0],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [2.0; 4],
    f_opt = 52.0 / 27.0,
    x_opt = Some(vec![2.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 2.0]),
    objective = |x| c::<S>(2.0) - x[0] * x[1] * x[2],
    constraints = |x, g| {
        g[0] = x[0] + x[1] * 2.0 + x[2] * 2.0 - x[3];
    }
);

hs_problem!(
    Hs042,
    "HS042",
    "convex quadratic objective, 1 linear + 1 nonlinear equality",
    n = 4,
    m = 2,
    x_l = [-INF; 4],
    x_u = [INF; 4],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [1.0; 4],
    f_opt = 28.0 - 10.0 * 2f64.sqrt(),
    x_opt = Some(vec![2.0, 2.0, 0.6 * 2f64.sqrt(), 0.8 * 2f64.sqrt()]),
    objective = |x| (x[0] - 1.0).powi(2)
        + (x[1] - 2.0).powi(2)
        + (x[2] - 3.0).powi(2)
        + (x[3] - 4.0).powi(2),
    constraints = |x, g| {
        g[0] = x[0] - 2.0;
        g[1] = x[2] * x[2] + x[3] * x[3] - 2.0;
    }
);

hs_problem!(
    Hs043,
    "HS043",
    "Rosen-Suzuki: convex quadratic objective, 3 convex quadratic inequalities",
    n = 4,
    m = 3,
    x_l = [-INF; 4],
    x_u = [INF; 4],
    g_l = [0.0; 3],
    g_u = [INF; 3],
    x0 = [0.0; 4],
    f_opt = -44.0,
    x_opt = Some(vec![0.0, 1.0, 2.0, -1.0]),
    objective = |x| x[0] * x[0] + x[1] * x[1] + x[2] * x[2] * 2.0 + x[3] * x[3]
        - x[0] * 5.0
        - x[1] * 5.0
        - x[2] * 21.0
        + x[3] * 7.0,
    constraints = |x, g| {
        g[0] = c::<S>(8.0) - x[0] * x[0] - x[1] * x[1] - x[2] * x[2] - x[3] * x[3] - x[0] + x[1]
            - x[2]
            + x[3];
        g[1] = c::<S>(10.0) - x[0] * x[0] - x[1] * x[1] * 2.0 - x[2] * x[2] - x[3] * x[3] * 2.0
            + x[0]
            + x[3];
        g[2] =
            c::<S>(5.0) - x[0] * x[0] * 2.0 - x[1] * x[1] - x[2] * x[2] - x[0] * 2.0 + x[1] + x[3];
    }
);

hs_problem!(
    Hs045,
    "HS045",
    "nonconvex product objective, box bounds only (start outside the box)",
    n = 5,
    m = 0,
    x_l = [0.0; 5],
    x_u = [1.0, 2.0, 3.0, 4.0, 5.0],
    g_l = [],
    g_u = [],
    x0 = [2.0; 5],
    f_opt = 1.0,
    x_opt = Some(vec![1.0, 2.0, 3.0, 4.0, 5.0]),
    objective = |x| c::<S>(2.0) - x[0] * x[1] * x[2] * x[3] * x[4] / 120.0,
    constraints = |_x, _g| {}
);

hs_problem!(
    Hs046,
    "HS046",
    "polynomial objective, 2 nonlinear (trigonometric) equalities, singular Hessian at x*",
    n = 5,
    m = 2,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [0.5 * std::f64::consts::SQRT_2, 1.75, 0.5, 2.0, 2.0],
    f_opt = 0.0,
    x_opt = Some(vec![1.0; 5]),
    objective = |x| (x[0] - x[1]).powi(2)
        + (x[2] - 1.0).powi(2)
        + (x[3] - 1.0).powi(4)
        + (x[4] - 1.0).powi(6),
    constraints = |x, g| {
        g[0] = x[0] * x[0] * x[3] + (x[3] - x[4]).sin() - 1.0;
        g[1] = x[1] + x[2].powi(4) * x[3] * x[3] - 2.0;
    }
);

hs_problem!(
    Hs047,
    "HS047",
    "nonconvex polynomial objective, 3 nonlinear equalities",
    n = 5,
    m = 3,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [
        2.0,
        std::f64::consts::SQRT_2,
        -1.0,
        2.0 - std::f64::consts::SQRT_2,
        0.5
    ],
    f_opt = 0.0,
    x_opt = Some(vec![1.0; 5]),
    objective = |x| (x[0] - x[1]).powi(2)
        + (x[1] - x[2]).powi(3)
        + (x[2] - x[3]).powi(4)
        + (x[3] - x[4]).powi(4),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * x[1] + x[2].powi(3) - 3.0;
        g[1] = x[1] - x[2] * x[2] + x[3] - 1.0;
        g[2] = x[0] * x[4] - 1.0;
    },
    // A feasible point with a lower objective exists: the published f* = 0 is local.
    other_local = vec![-0.026714182693939846]
);

hs_problem!(
    Hs048,
    "HS048",
    "convex quadratic objective, 2 linear equalities",
    n = 5,
    m = 2,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [3.0, 5.0, -3.0, 2.0, -2.0],
    f_opt = 0.0,
    x_opt = Some(vec![1.0; 5]),
    objective = |x| (x[0] - 1.0).powi(2) + (x[1] - x[2]).powi(2) + (x[3] - x[4]).powi(2),
    constraints = |x, g| {
        g[0] = x[0] + x[1] + x[2] + x[3] + x[4] - 5.0;
        g[1] = x[2] - (x[3] + x[4]) * 2.0 + 3.0;
    }
);

hs_problem!(
    Hs049,
    "HS049",
    "convex polynomial objective, 2 linear equalities",
    n = 5,
    m = 2,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [10.0, 7.0, 2.0, -3.0, 0.8],
    f_opt = 0.0,
    x_opt = Some(vec![1.0; 5]),
    objective = |x| (x[0] - x[1]).powi(2)
        + (x[2] - 1.0).powi(2)
        + (x[3] - 1.0).powi(4)
        + (x[4] - 1.0).powi(6),
    constraints = |x, g| {
        g[0] = x[0] + x[1] + x[2] + x[3] * 4.0 - 7.0;
        g[1] = x[2] + x[4] * 5.0 - 6.0;
    }
);

hs_problem!(
    Hs050,
    "HS050",
    "convex polynomial objective, 3 linear equalities",
    n = 5,
    m = 3,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [35.0, -31.0, 11.0, 5.0, -5.0],
    f_opt = 0.0,
    x_opt = Some(vec![1.0; 5]),
    objective = |x| (x[0] - x[1]).powi(2)
        + (x[1] - x[2]).powi(2)
        + (x[2] - x[3]).powi(4)
        + (x[3] - x[4]).powi(2),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * 2.0 + x[2] * 3.0 - 6.0;
        g[1] = x[1] + x[2] * 2.0 + x[3] * 3.0 - 6.0;
        g[2] = x[2] + x[3] * 2.0 + x[4] * 3.0 - 6.0;
    }
);

hs_problem!(
    Hs051,
    "HS051",
    "convex quadratic objective, 3 linear equalities",
    n = 5,
    m = 3,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [2.5, 0.5, 2.0, -1.0, 0.5],
    f_opt = 0.0,
    x_opt = Some(vec![1.0; 5]),
    objective = |x| (x[0] - x[1]).powi(2)
        + (x[1] + x[2] - 2.0).powi(2)
        + (x[3] - 1.0).powi(2)
        + (x[4] - 1.0).powi(2),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * 3.0 - 4.0;
        g[1] = x[2] + x[3] - x[4] * 2.0;
        g[2] = x[1] - x[4];
    }
);

hs_problem!(
    Hs052,
    "HS052",
    "convex quadratic objective, 3 linear equalities",
    n = 5,
    m = 3,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [2.0; 5],
    f_opt = 1859.0 / 349.0,
    x_opt = Some(vec![
        -33.0 / 349.0,
        11.0 / 349.0,
        180.0 / 349.0,
        -158.0 / 349.0,
        11.0 / 349.0
    ]),
    objective = |x| (x[0] * 4.0 - x[1]).powi(2)
        + (x[1] + x[2] - 2.0).powi(2)
        + (x[3] - 1.0).powi(2)
        + (x[4] - 1.0).powi(2),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * 3.0;
        g[1] = x[2] + x[3] - x[4] * 2.0;
        g[2] = x[1] - x[4];
    }
);

hs_problem!(
    Hs053,
    "HS053",
    "convex quadratic objective, 3 linear equalities, box bounds",
    n = 5,
    m = 3,
    x_l = [-10.0; 5],
    x_u = [10.0; 5],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [2.0; 5],
    f_opt = 176.0 / 43.0,
    x_opt = Some(vec![
        -33.0 / 43.0,
        11.0 / 43.0,
        27.0 / 43.0,
        -5.0 / 43.0,
        11.0 / 43.0
    ]),
    objective = |x| (x[0] - x[1]).powi(2)
        + (x[1] + x[2] - 2.0).powi(2)
        + (x[3] - 1.0).powi(2)
        + (x[4] - 1.0).powi(2),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * 3.0;
        g[1] = x[2] + x[3] - x[4] * 2.0;
        g[2] = x[1] - x[4];
    }
);

hs_problem!(
    Hs055,
    "HS055",
    "nonconvex (exponential) objective, 6 linear equalities of rank 5 (LICQ fails), bounds",
    n = 6,
    m = 6,
    x_l = [0.0; 6],
    x_u = [1.0, INF, INF, 1.0, INF, INF],
    g_l = [0.0; 6],
    g_u = [0.0; 6],
    x0 = [1.0, 2.0, 0.0, 0.0, 0.0, 2.0],
    f_opt = 19.0 / 3.0,
    x_opt = Some(vec![0.0, 4.0 / 3.0, 5.0 / 3.0, 1.0, 2.0 / 3.0, 1.0 / 3.0]),
    objective = |x| x[0] + x[1] * 2.0 + x[4] * 4.0 + (x[0] * x[3]).exp(),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * 2.0 + x[4] * 5.0 - 6.0;
        g[1] = x[0] + x[1] + x[2] - 3.0;
        g[2] = x[3] + x[4] + x[5] - 2.0;
        g[3] = x[0] + x[3] - 1.0;
        g[4] = x[1] + x[4] - 2.0;
        g[5] = x[2] + x[5] - 2.0;
    },
    // The feasible set is the segment x = (3t - 4, t, 7 - 4t, 5 - 3t, 2 - t, 4t - 5),
    // t in [4/3, 5/3], on which f = t + 4 + exp((3t - 4)(5 - 3t)) has an interior maximum:
    // both ends are local minima, f* = 19/3 at t = 4/3 and 20/3 at t = 5/3.
    other_local = vec![20.0 / 3.0]
);

hs_problem!(
    Hs060,
    "HS060",
    "polynomial objective, 1 nonlinear equality, box bounds",
    n = 3,
    m = 1,
    x_l = [-10.0; 3],
    x_u = [10.0; 3],
    g_l = [0.0],
    g_u = [0.0],
    x0 = [2.0; 3],
    f_opt = 0.03256820025,
    x_opt = Some(vec![
        1.104859019722535,
        1.1966741822700502,
        1.5352622603304638
    ]),
    objective = |x| (x[0] - 1.0).powi(2) + (x[0] - x[1]).powi(2) + (x[1] - x[2]).powi(4),
    constraints = |x, g| {
        g[0] = x[0] * (x[1] * x[1] + 1.0) + x[2].powi(4) - 4.0 - 3.0 * 2f64.sqrt();
    }
);

hs_problem!(
    Hs061,
    "HS061",
    "convex quadratic objective, 2 nonlinear equalities",
    n = 3,
    m = 2,
    x_l = [-INF; 3],
    x_u = [INF; 3],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [0.0; 3],
    f_opt = -143.6461422,
    x_opt = Some(vec![
        5.326770133645947,
        -2.1189986315401246,
        3.2104642241557197
    ]),
    objective = |x| x[0] * x[0] * 4.0 + x[1] * x[1] * 2.0 + x[2] * x[2] * 2.0 - x[0] * 33.0
        + x[1] * 16.0
        - x[2] * 24.0,
    constraints = |x, g| {
        g[0] = x[0] * 3.0 - x[1] * x[1] * 2.0 - 7.0;
        g[1] = x[0] * 4.0 - x[2] * x[2] - 11.0;
    }
);

hs_problem!(
    Hs063,
    "HS063",
    "nonconvex quadratic objective, 1 linear + 1 nonlinear equality, bounds",
    n = 3,
    m = 2,
    x_l = [0.0; 3],
    x_u = [INF; 3],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [2.0; 3],
    f_opt = 961.7151721,
    x_opt = Some(vec![
        3.5121212256463292,
        0.21698795098332754,
        3.552171269832871
    ]),
    objective = |x| c::<S>(1000.0)
        - x[0] * x[0]
        - x[1] * x[1] * 2.0
        - x[2] * x[2]
        - x[0] * x[1]
        - x[0] * x[2],
    constraints = |x, g| {
        g[0] = x[0] * 8.0 + x[1] * 14.0 + x[2] * 7.0 - 56.0;
        g[1] = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] - 25.0;
    }
);

hs_problem!(
    Hs064,
    "HS064",
    "convex (reciprocal) objective, 1 nonlinear inequality, positive lower bounds",
    n = 3,
    m = 1,
    x_l = [1e-5; 3],
    x_u = [INF; 3],
    g_l = [0.0],
    g_u = [INF],
    x0 = [1.0; 3],
    f_opt = 6299.842428,
    x_opt = Some(vec![
        108.73470510567533,
        85.126212777193,
        204.32459661759705
    ]),
    objective = |x| x[0] * 5.0
        + x[0].recip() * 50000.0
        + x[1] * 20.0
        + x[1].recip() * 72000.0
        + x[2] * 10.0
        + x[2].recip() * 144000.0,
    constraints = |x, g| {
        g[0] = c::<S>(1.0) - x[0].recip() * 4.0 - x[1].recip() * 32.0 - x[2].recip() * 120.0;
    }
);

hs_problem!(
    Hs065,
    "HS065",
    "convex quadratic objective, 1 convex inequality, box bounds",
    n = 3,
    m = 1,
    x_l = [-4.5, -4.5, -5.0],
    x_u = [4.5, 4.5, 5.0],
    g_l = [0.0],
    g_u = [INF],
    x0 = [-5.0, 5.0, 0.0],
    f_opt = 0.9535288567,
    x_opt = Some(vec![
        3.650461725177504,
        3.6504617251559295,
        4.620417555393201
    ]),
    objective =
        |x| (x[0] - x[1]).powi(2) + (x[0] + x[1] - 10.0).powi(2) / 9.0 + (x[2] - 5.0).powi(2),
    constraints = |x, g| {
        g[0] = c::<S>(48.0) - x[0] * x[0] - x[1] * x[1] - x[2] * x[2];
    }
);

hs_problem!(
    Hs066,
    "HS066",
    "linear objective, 2 exponential inequalities, bounds",
    n = 3,
    m = 2,
    x_l = [0.0; 3],
    x_u = [100.0, 100.0, 10.0],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [0.0, 1.05, 2.9],
    f_opt = 0.5181632741,
    x_opt = Some(vec![0.1841264864649, 1.2021678714443, 3.3273223167673]),
    objective = |x| x[2] * 0.2 - x[0] * 0.8,
    constraints = |x, g| {
        g[0] = x[1] - x[0].exp();
        g[1] = x[2] - x[1].exp();
    }
);

hs_problem!(
    Hs071,
    "HS071",
    "nonconvex, 1 inequality + 1 equality, bounds (IPOPT's example)",
    n = 4,
    m = 2,
    x_l = [1.0; 4],
    x_u = [5.0; 4],
    g_l = [25.0, 40.0],
    g_u = [INF, 40.0],
    x0 = [1.0, 5.0, 5.0, 1.0],
    f_opt = 17.0140172891551,
    x_opt = Some(vec![
        1.0,
        4.742999637588604,
        3.821149983761315,
        1.3794082932312908
    ]),
    objective = |x| x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2],
    constraints = |x, g| {
        g[0] = x[0] * x[1] * x[2] * x[3];
        g[1] = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3];
    }
);

hs_problem!(
    Hs072,
    "HS072",
    "linear objective, 2 convex (reciprocal) inequalities, bounds",
    n = 4,
    m = 2,
    x_l = [0.001; 4],
    x_u = [4e5, 3e5, 2e5, 1e5],
    g_l = [0.0; 2],
    g_u = [INF; 2],
    x0 = [1.0; 4],
    f_opt = 727.67937,
    x_opt = Some(vec![
        193.40742727808797,
        179.54707604948896,
        185.01806327787887,
        168.70679118422058
    ]),
    objective = |x| x[0] + x[1] + x[2] + x[3] + 1.0,
    constraints = |x, g| {
        g[0] = c::<S>(0.0401)
            - x[0].recip() * 4.0
            - x[1].recip() * 2.25
            - x[2].recip()
            - x[3].recip() * 0.25;
        g[1] = c::<S>(0.010085)
            - x[0].recip() * 0.16
            - x[1].recip() * 0.36
            - x[2].recip() * 0.64
            - x[3].recip() * 0.64;
    }
);

hs_problem!(
    Hs073,
    "HS073",
    "cattle feed: linear objective, 1 linear + 1 nonlinear (square-root) inequality + 1 linear equality, bounds",
    n = 4,
    m = 3,
    x_l = [0.0; 4],
    x_u = [INF; 4],
    g_l = [0.0; 3],
    g_u = [INF, INF, 0.0],
    x0 = [1.0; 4],
    f_opt = 29.894378,
    x_opt = Some(vec![0.6355215686973, 0.0, 0.3127018806958, 0.0517765505423]),
    objective = |x| x[0] * 24.55 + x[1] * 26.75 + x[2] * 39.0 + x[3] * 40.5,
    constraints = |x, g| {
        g[0] = x[0] * 2.3 + x[1] * 5.6 + x[2] * 11.1 + x[3] * 1.3 - 5.0;
        g[1] = x[0] * 12.0 + x[1] * 11.9 + x[2] * 41.8 + x[3] * 52.1
            - 21.0
            - (x[0] * x[0] * 0.28 + x[1] * x[1] * 0.19 + x[2] * x[2] * 20.5 + x[3] * x[3] * 0.62)
                .sqrt()
                * 1.645;
        g[2] = x[0] + x[1] + x[2] + x[3] - 1.0;
    }
);

hs_problem!(
    Hs074,
    "HS074",
    "cubic objective, 2 linear inequalities + 3 trigonometric equalities, bounds",
    n = 4,
    m = 5,
    x_l = [0.0, 0.0, -0.55, -0.55],
    x_u = [1200.0, 1200.0, 0.55, 0.55],
    g_l = [0.0; 5],
    g_u = [INF, INF, 0.0, 0.0, 0.0],
    x0 = [0.0; 4],
    f_opt = 5126.4981,
    x_opt = Some(vec![
        679.9453549915291,
        1026.0670950620606,
        0.1188763394343,
        -0.3962335650973
    ]),
    objective = |x| x[0] * 3.0 + x[0].powi(3) * 1e-6 + x[1] * 2.0 + x[1].powi(3) * (2e-6 / 3.0),
    constraints = |x, g| {
        g[0] = x[3] - x[2] + 0.55;
        g[1] = x[2] - x[3] + 0.55;
        g[2] = (-x[2] - 0.25).sin() * 1000.0 + (-x[3] - 0.25).sin() * 1000.0 + 894.8 - x[0];
        g[3] = (x[2] - 0.25).sin() * 1000.0 + (x[2] - x[3] - 0.25).sin() * 1000.0 + 894.8 - x[1];
        g[4] = (x[3] - 0.25).sin() * 1000.0 + (x[3] - x[2] - 0.25).sin() * 1000.0 + 1294.8;
    }
);

hs_problem!(
    Hs076,
    "HS076",
    "convex quadratic objective, 3 linear inequalities, bounds",
    n = 4,
    m = 3,
    x_l = [0.0; 4],
    x_u = [INF; 4],
    g_l = [0.0; 3],
    g_u = [INF; 3],
    x0 = [0.5; 4],
    f_opt = -4.681818181,
    x_opt = Some(vec![
        0.27272727337792213,
        2.0909090899029428,
        0.0,
        0.5454545468161924
    ]),
    objective = |x| x[0] * x[0] + x[1] * x[1] * 0.5 + x[2] * x[2] + x[3] * x[3] * 0.5 - x[0] * x[2]
        + x[2] * x[3]
        - x[0]
        - x[1] * 3.0
        + x[2]
        - x[3],
    constraints = |x, g| {
        g[0] = c::<S>(5.0) - x[0] - x[1] * 2.0 - x[2] - x[3];
        g[1] = c::<S>(4.0) - x[0] * 3.0 - x[1] - x[2] * 2.0 + x[3];
        g[2] = x[1] + x[2] * 4.0 - 1.5;
    }
);

hs_problem!(
    Hs077,
    "HS077",
    "polynomial objective, 2 nonlinear (trigonometric) equalities",
    n = 5,
    m = 2,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 2],
    g_u = [0.0; 2],
    x0 = [2.0; 5],
    f_opt = 0.24150513,
    x_opt = Some(vec![
        1.1661721896876216,
        1.1821113887508405,
        1.3802570431226258,
        1.5060362736776196,
        0.6109201960945887
    ]),
    objective = |x| (x[0] - 1.0).powi(2)
        + (x[0] - x[1]).powi(2)
        + (x[2] - 1.0).powi(2)
        + (x[3] - 1.0).powi(4)
        + (x[4] - 1.0).powi(6),
    constraints = |x, g| {
        g[0] = x[0] * x[0] * x[3] + (x[3] - x[4]).sin() - 2.0 * 2f64.sqrt();
        g[1] = x[1] + x[2].powi(4) * x[3] * x[3] - 8.0 - 2f64.sqrt();
    }
);

/// The constraints shared by HS078, HS080 and HS081.
fn hs078_constraints<S: Scalar>(x: &[S], g: &mut [S]) {
    g[0] = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3] + x[4] * x[4] - 10.0;
    g[1] = x[1] * x[2] - x[3] * x[4] * 5.0;
    g[2] = x[0].powi(3) + x[1].powi(3) + 1.0;
}

hs_problem!(
    Hs078,
    "HS078",
    "nonconvex product objective, 3 nonlinear equalities",
    n = 5,
    m = 3,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [-2.0, 1.5, 2.0, -1.0, -1.0],
    f_opt = -2.919700,
    x_opt = Some(vec![
        -1.7171435700296,
        1.5957096897611,
        1.8272457536051,
        -0.7636430770765,
        -0.7636430793729
    ]),
    objective = |x| x[0] * x[1] * x[2] * x[3] * x[4],
    constraints = |x, g| {
        hs078_constraints(x, g);
    }
);

hs_problem!(
    Hs079,
    "HS079",
    "polynomial objective, 3 nonlinear equalities",
    n = 5,
    m = 3,
    x_l = [-INF; 5],
    x_u = [INF; 5],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [2.0; 5],
    f_opt = 0.0787768209,
    x_opt = Some(vec![
        1.1911274563402496,
        1.3626031649665749,
        1.4728179315055163,
        1.635016619146057,
        1.6790814361248951
    ]),
    objective = |x| (x[0] - 1.0).powi(2)
        + (x[0] - x[1]).powi(2)
        + (x[1] - x[2]).powi(2)
        + (x[2] - x[3]).powi(4)
        + (x[3] - x[4]).powi(4),
    constraints = |x, g| {
        g[0] = x[0] + x[1] * x[1] + x[2].powi(3) - 2.0 - 3.0 * 2f64.sqrt();
        g[1] = x[1] - x[2] * x[2] + x[3] + 2.0 - 2.0 * 2f64.sqrt();
        g[2] = x[0] * x[4] - 2.0;
    }
);

hs_problem!(
    Hs080,
    "HS080",
    "nonconvex exponential objective, 3 nonlinear equalities, box bounds",
    n = 5,
    m = 3,
    x_l = [-2.3, -2.3, -3.2, -3.2, -3.2],
    x_u = [2.3, 2.3, 3.2, 3.2, 3.2],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [-2.0, 2.0, 2.0, -1.0, -1.0],
    f_opt = 0.0539498478,
    x_opt = Some(vec![
        -1.7171435710894762,
        1.5957096909884676,
        1.8272457516356577,
        -0.7636430774569265,
        -0.7636430787567742
    ]),
    objective = |x| (x[0] * x[1] * x[2] * x[3] * x[4]).exp(),
    constraints = |x, g| {
        hs078_constraints(x, g);
    }
);

hs_problem!(
    Hs081,
    "HS081",
    "nonconvex exponential-polynomial objective, 3 nonlinear equalities, box bounds",
    n = 5,
    m = 3,
    x_l = [-2.3, -2.3, -3.2, -3.2, -3.2],
    x_u = [2.3, 2.3, 3.2, 3.2, 3.2],
    g_l = [0.0; 3],
    g_u = [0.0; 3],
    x0 = [-2.0, 2.0, 2.0, -1.0, -1.0],
    f_opt = 0.0539498478,
    x_opt = Some(vec![
        -1.717143570298708,
        1.5957096900727645,
        1.8272457531049642,
        -0.7636430779515118,
        -0.763643078438023
    ]),
    objective = |x| (x[0] * x[1] * x[2] * x[3] * x[4]).exp()
        - (x[0].powi(3) + x[1].powi(3) + 1.0).powi(2) * 0.5,
    constraints = |x, g| {
        hs078_constraints(x, g);
    }
);

hs_problem!(
    Hs083,
    "HS083",
    "Colville 3: convex quadratic objective, 3 two-sided nonconvex quadratic inequalities, box bounds",
    n = 5,
    m = 3,
    x_l = [78.0, 33.0, 27.0, 27.0, 27.0],
    x_u = [102.0, 45.0, 45.0, 45.0, 45.0],
    g_l = [0.0; 3],
    g_u = [92.0, 20.0, 5.0],
    x0 = [78.0, 33.0, 27.0, 27.0, 27.0],
    f_opt = -30665.53867,
    x_opt = Some(vec![78.0, 33.0, 29.9952560252438, 45.0, 36.7758129056993]),
    objective =
        |x| x[2] * x[2] * 5.3578547 + x[0] * x[4] * 0.8356891 + x[0] * 37.293239 - 40792.141,
    constraints = |x, g| {
        g[0] =
            x[1] * x[4] * 0.0056858 + x[0] * x[3] * 0.0006262 - x[2] * x[4] * 0.0022053 + 85.334407;
        g[1] =
            x[1] * x[4] * 0.0071317 + x[0] * x[1] * 0.0029955 + x[2] * x[2] * 0.0021813 + 80.51249
                - 90.0;
        g[2] =
            x[2] * x[4] * 0.0047026 + x[0] * x[2] * 0.0012547 + x[2] * x[3] * 0.0019085 + 9.300961
                - 20.0;
    }
);

hs_problem!(
    Hs100,
    "HS100",
    "polynomial objective, 4 nonlinear inequalities",
    n = 7,
    m = 4,
    x_l = [-INF; 7],
    x_u = [INF; 7],
    g_l = [0.0; 4],
    g_u = [INF; 4],
    x0 = [1.0, 2.0, 0.0, 4.0, 0.0, 1.0, 1.0],
    f_opt = 680.6300573,
    x_opt = Some(vec![
        2.3304993820600157,
        1.951372371519821,
        -0.47754136146199255,
        4.365726233599571,
        -0.62448696979129,
        1.0381309935860974,
        1.5942267140102404
    ]),
    objective = |x| (x[0] - 10.0).powi(2)
        + (x[1] - 12.0).powi(2) * 5.0
        + x[2].powi(4)
        + (x[3] - 11.0).powi(2) * 3.0
        + x[4].powi(6) * 10.0
        + x[5] * x[5] * 7.0
        + x[6].powi(4)
        - x[5] * x[6] * 4.0
        - x[5] * 10.0
        - x[6] * 8.0,
    constraints = |x, g| {
        g[0] = c::<S>(127.0)
            - x[0] * x[0] * 2.0
            - x[1].powi(4) * 3.0
            - x[2]
            - x[3] * x[3] * 4.0
            - x[4] * 5.0;
        g[1] = c::<S>(282.0) - x[0] * 7.0 - x[1] * 3.0 - x[2] * x[2] * 10.0 - x[3] + x[4];
        g[2] = c::<S>(196.0) - x[0] * 23.0 - x[1] * x[1] - x[5] * x[5] * 6.0 + x[6] * 8.0;
        g[3] =
            x[0] * x[0] * -4.0 - x[1] * x[1] + x[0] * x[1] * 3.0 - x[2] * x[2] * 2.0 - x[5] * 5.0
                + x[6] * 11.0;
    }
);

hs_problem!(
    Hs106,
    "HS106",
    "heat exchanger design: linear objective, 3 linear + 3 bilinear inequalities, badly scaled bounds",
    n = 8,
    m = 6,
    x_l = [100.0, 1000.0, 1000.0, 10.0, 10.0, 10.0, 10.0, 10.0],
    x_u = [
        10000.0, 10000.0, 10000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0
    ],
    g_l = [0.0; 6],
    g_u = [INF; 6],
    x0 = [5000.0, 5000.0, 5000.0, 200.0, 350.0, 150.0, 225.0, 425.0],
    // The 1981 book prints 7049.330923 from a less accurate solution; this is the value
    // of Schittkowski's later collection, confirmed by a local solve.
    f_opt = 7049.24802052867,
    x_opt = Some(vec![
        579.3066848430833,
        1359.9706661868295,
        5109.97066949876,
        182.01769961600723,
        295.6011732200496,
        217.9823003839928,
        286.41652639595765,
        395.6011732200496
    ]),
    objective = |x| x[0] + x[1] + x[2],
    constraints = |x, g| {
        g[0] = c::<S>(1.0) - (x[3] + x[5]) * 0.0025;
        g[1] = c::<S>(1.0) - (x[4] + x[6] - x[3]) * 0.0025;
        g[2] = c::<S>(1.0) - (x[7] - x[4]) * 0.01;
        g[3] = x[0] * x[5] - x[3] * 833.33252 - x[0] * 100.0 + 83333.333;
        g[4] = x[1] * x[6] - x[4] * 1250.0 - x[1] * x[3] + x[3] * 1250.0;
        g[5] = x[2] * x[7] - 1250000.0 - x[2] * x[4] + x[4] * 2500.0;
    }
);

hs_problem!(
    Hs110,
    "HS110",
    "nonconvex logarithmic objective in 10 variables, box bounds only",
    n = 10,
    m = 0,
    x_l = [2.001; 10],
    x_u = [9.999; 10],
    g_l = [],
    g_u = [],
    x0 = [9.0; 10],
    f_opt = -45.77846971,
    x_opt = Some(vec![9.350265833; 10]),
    objective = |x| {
        let mut sum = c::<S>(0.0);
        let mut prod = c::<S>(1.0);
        for &xi in x {
            sum += (xi - 2.0).ln().powi(2) + (c::<S>(10.0) - xi).ln().powi(2);
            prod *= xi;
        }
        sum - prod.powf(0.2)
    },
    constraints = |_x, _g| {}
);

hs_problem!(
    Hs113,
    "HS113",
    "Wong 2: convex quadratic objective, 3 linear + 5 convex quadratic inequalities",
    n = 10,
    m = 8,
    x_l = [-INF; 10],
    x_u = [INF; 10],
    g_l = [0.0; 8],
    g_u = [INF; 8],
    x0 = [2.0, 3.0, 5.0, 5.0, 1.0, 2.0, 7.0, 3.0, 6.0, 10.0],
    f_opt = 24.3062091,
    x_opt = Some(vec![
        2.1719963715541764,
        2.363682972977451,
        8.7739257383903,
        5.0959844880823,
        0.9906547651103086,
        1.4305739796013754,
        1.321644208730731,
        9.828725808340366,
        8.280091670532691,
        8.375926663087213
    ]),
    objective = |x| x[0] * x[0] + x[1] * x[1] + x[0] * x[1] - x[0] * 14.0 - x[1] * 16.0
        + (x[2] - 10.0).powi(2)
        + (x[3] - 5.0).powi(2) * 4.0
        + (x[4] - 3.0).powi(2)
        + (x[5] - 1.0).powi(2) * 2.0
        + x[6] * x[6] * 5.0
        + (x[7] - 11.0).powi(2) * 7.0
        + (x[8] - 10.0).powi(2) * 2.0
        + (x[9] - 7.0).powi(2)
        + 45.0,
    constraints = |x, g| {
        g[0] = c::<S>(105.0) - x[0] * 4.0 - x[1] * 5.0 + x[6] * 3.0 - x[7] * 9.0;
        g[1] = x[0] * -10.0 + x[1] * 8.0 + x[6] * 17.0 - x[7] * 2.0;
        g[2] = x[0] * 8.0 - x[1] * 2.0 - x[8] * 5.0 + x[9] * 2.0 + 12.0;
        g[3] = (x[0] - 2.0).powi(2) * -3.0 - (x[1] - 3.0).powi(2) * 4.0 - x[2] * x[2] * 2.0
            + x[3] * 7.0
            + 120.0;
        g[4] = x[0] * x[0] * -5.0 - x[1] * 8.0 - (x[2] - 6.0).powi(2) + x[3] * 2.0 + 40.0;
        g[5] = (x[0] - 8.0).powi(2) * -0.5 - (x[1] - 4.0).powi(2) * 2.0 - x[4] * x[4] * 3.0
            + x[5]
            + 30.0;
        g[6] = -(x[0] * x[0]) - (x[1] - 2.0).powi(2) * 2.0 + x[0] * x[1] * 2.0 - x[4] * 14.0
            + x[5] * 6.0;
        g[7] = x[0] * 3.0 - x[1] * 6.0 - (x[8] - 8.0).powi(2) * 12.0 + x[9] * 7.0;
    }
);
