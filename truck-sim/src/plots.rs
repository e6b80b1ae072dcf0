//! `plots.svg`: the run's signals against sim time, the thesis's kind of figures, drawn with
//! `plotters` (SVG backend: text stays SVG text, so no font files are read) from the run
//! directory's logs, so that `truck-sim replay` draws the same picture: vRef against the true
//! speed, curvature demand against the true curvature, brake demand, lateral error (the
//! estimate's and the truth's), footprint clearance to the nearest static and moving obstacle,
//! the controller's tick time and the moving-obstacle method engaged (4.3.3).

use crate::eval::{self, RunRecord};
use crate::runlog;
use config::Loaded;
use ipc_types::bus::Topic;
use ipc_types::{Actuation, ControllerState, ControllerTiming, PathMsg, Truth};
use plotters::prelude::*;
use std::path::Path;

/// The file's name in a run directory.
pub const FILE: &str = "plots.svg";

const WIDTH: u32 = 1000;
/// The clearance panel's axis ends here: what matters is near 0, and a far obstacle would
/// flatten it.
const CLEARANCE_AXIS_M: f64 = 10.0;
const PANEL_HEIGHT: u32 = 210;
const SPEED: RGBColor = RGBColor(31, 119, 180);
const TRUTH: RGBColor = RGBColor(214, 39, 40);
const OTHER: RGBColor = RGBColor(44, 160, 44);
const GREYISH: RGBColor = RGBColor(120, 120, 120);
const METHODS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// One curve of a panel.
struct Curve {
    label: &'static str,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

fn curve(label: &'static str, color: RGBColor, points: Vec<(f64, f64)>) -> Curve {
    Curve {
        label,
        color,
        dashed: false,
        points,
    }
}

/// Y range over every curve, at most up to `cap`, padded by 5 % (and a minimum span, so that
/// a flat line shows).
fn y_range(curves: &[Curve], min_span: f64, cap: Option<f64>) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, y) in curves.iter().flat_map(|c| c.points.iter()) {
        if y.is_finite() {
            lo = lo.min(*y);
            hi = hi.max(*y);
        }
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if let Some(c) = cap.filter(|&c| c > lo) {
        hi = hi.min(c);
    }
    if hi - lo < min_span {
        let mid = 0.5 * (hi + lo);
        lo = mid - 0.5 * min_span;
        hi = mid + 0.5 * min_span;
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("plots.svg: {e:?}")
}

/// One panel of line curves against sim time.
fn line_panel(
    area: &Area,
    title: &str,
    y_desc: &str,
    t_end: f64,
    curves: &[Curve],
    min_span: f64,
    y_cap: Option<f64>,
) -> Result<(), String> {
    let (lo, hi) = y_range(curves, min_span, y_cap);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(6)
        .margin_right(16)
        .x_label_area_size(34)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("sim time [s]")
        .y_desc(y_desc)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for c in curves.iter().filter(|c| !c.points.is_empty()) {
        let color = c.color;
        let style = color.stroke_width(if c.dashed { 1 } else { 2 });
        let pts = c.points.iter().copied().filter(|p| p.1.is_finite());
        let series = if c.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                .map_err(err)?
        } else {
            chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(err)?
        };
        series.label(c.label).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(2))
        });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// Runs of consecutive ticks with method `m` engaged, as (start, end) sim times.
fn method_spans(states: &[ControllerState], m: u32, dt: f64) -> Vec<(f64, f64)> {
    let mut spans: Vec<(f64, f64)> = Vec::new();
    let mut prev_tick = None;
    for s in states
        .iter()
        .filter(|s| s.mpc_methods & (1 << (m - 1)) != 0)
    {
        let t = s.header.sim_time_ns as f64 * 1e-9;
        match (spans.last_mut(), prev_tick) {
            (Some(last), Some(p)) if s.tick == p + 1 => last.1 = t + dt,
            _ => spans.push((t, t + dt)),
        }
        prev_tick = Some(s.tick);
    }
    spans
}

fn methods_panel(
    area: &Area,
    t_end: f64,
    states: &[ControllerState],
    dt: f64,
) -> Result<(), String> {
    let spans: Vec<Vec<(f64, f64)>> = (1..=4).map(|m| method_spans(states, m, dt)).collect();
    let ticks: Vec<usize> = (1..=4u32)
        .map(|m| {
            states
                .iter()
                .filter(|s| s.mpc_methods & (1 << (m - 1)) != 0)
                .count()
        })
        .collect();
    let title = if ticks.iter().all(|&n| n == 0) {
        "Moving-obstacle method engaged (4.3.3): none on any tick".to_string()
    } else {
        "Moving-obstacle method engaged (4.3.3)".to_string()
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(6)
        .margin_right(16)
        .x_label_area_size(34)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, 0.5..4.5)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("sim time [s]")
        .y_desc("method")
        .y_labels(4)
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    const NAMES: [&str; 4] = ["1 pass behind", "2 yield", "3 pass ahead", "4 time-varying"];
    for (i, sp) in spans.iter().enumerate() {
        let color = METHODS[i];
        let y = (i + 1) as f64;
        let label = format!("{} ({} ticks)", NAMES[i], ticks[i]);
        chart
            .draw_series(
                sp.iter()
                    .map(|&(a, b)| Rectangle::new([(a, y - 0.3), (b, y + 0.3)], color.filled())),
            )
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], color.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// Draws `plots.svg` of the run in `dir` from its logs; `loaded` is its scenario (footprint,
/// control rate).
pub fn plots_svg(dir: &Path, loaded: &Loaded) -> Result<String, String> {
    let secs = |ns: u64| ns as f64 * 1e-9;
    let acts: Vec<Actuation> = runlog::read_all(dir, Topic::Actuation)?;
    let timing: Vec<ControllerTiming> = runlog::read_all(dir, Topic::ControllerTiming)?;
    let mut rec = RunRecord::default();
    for t in runlog::read_all::<Truth>(dir, Topic::Truth)? {
        rec.on_truth(&t);
    }
    for s in runlog::read_all::<ControllerState>(dir, Topic::ControllerState)? {
        rec.on_state(&s);
    }
    for p in runlog::read_all::<PathMsg>(dir, Topic::Path)? {
        rec.on_path(&p);
    }
    let t_end = rec
        .truths
        .last()
        .map(|t| secs(t.header.sim_time_ns))
        .unwrap_or(1.0)
        .max(0.1);
    let dt = 1.0 / loaded.params.controller.rate_hz;
    let a = |f: fn(&Actuation) -> f64| -> Vec<(f64, f64)> {
        acts.iter()
            .map(|x| (secs(x.header.sim_time_ns), f(x)))
            .collect()
    };
    let tr = |f: fn(&Truth) -> f64| -> Vec<(f64, f64)> {
        rec.truths
            .iter()
            .map(|x| (secs(x.header.sim_time_ns), f(x)))
            .collect()
    };

    // Clearance now (not the running minimum): the true footprint to each active obstacle.
    let fp = loaded.params.vehicle.footprint();
    let mut clear_static = Vec::new();
    let mut clear_moving = Vec::new();
    for t in &rec.truths {
        let k = &t.truck;
        let (mut s, mut m) = (f64::INFINITY, f64::INFINITY);
        for o in t.obstacles().iter().filter(|o| o.active) {
            let c = fp.circle_clearance(k.x, k.y, k.psi, o.x, o.y, o.radius);
            if o.moving {
                m = m.min(c);
            } else {
                s = s.min(c);
            }
        }
        let ts = secs(t.header.sim_time_ns);
        if s.is_finite() {
            clear_static.push((ts, s));
        }
        if m.is_finite() {
            clear_moving.push((ts, m));
        }
    }
    let run_min: Vec<(f64, f64)> = tr(|t| t.min_clearance_m)
        .into_iter()
        .filter(|p| p.1.is_finite())
        .collect();

    let est_lat: Vec<(f64, f64)> = rec
        .states
        .iter()
        .filter(|s| s.path_request_id != 0)
        .map(|s| (secs(s.header.sim_time_ns), s.lateral_error_m))
        .collect();
    let true_lat = eval::true_lateral_errors(&rec);
    let step: Vec<(f64, f64)> = timing
        .iter()
        .map(|t| (secs(t.header.sim_time_ns), t.step_ns as f64 * 1e-3))
        .collect();
    let qp: Vec<(f64, f64)> = timing
        .iter()
        .filter(|t| t.qp_solve_ns > 0)
        .map(|t| (secs(t.header.sim_time_ns), t.qp_solve_ns as f64 * 1e-3))
        .collect();

    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (WIDTH, 7 * PANEL_HEIGHT + 40)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(40);
        head.draw_text(
            &format!(
                "{}: {} ({} controller, seed {})",
                loaded.scenario.name,
                rec.last_truth
                    .as_ref()
                    .map(|t| t.outcome.as_str())
                    .unwrap_or("no truth logged"),
                loaded.params.controller.kind.as_str(),
                loaded.scenario.seed
            ),
            &("sans-serif", 20).into_font().color(&BLACK),
            (12, 10),
        )
        .map_err(err)?;
        let panels = body.split_evenly((7, 1));
        line_panel(
            &panels[0],
            "Speed: reference vRef against the true speed",
            "speed [m/s]",
            t_end,
            &[
                curve("vRef (command)", SPEED, a(|x| x.vref_mps)),
                curve("v (truth)", TRUTH, tr(|t| t.truck.v)),
            ],
            0.5,
            None,
        )?;
        line_panel(
            &panels[1],
            "Curvature: demand against the true curvature",
            "curvature [1/m]",
            t_end,
            &[
                curve("demand c_d (command)", SPEED, a(|x| x.curvature_demand_1pm)),
                curve("c (truth)", TRUTH, tr(|t| t.truck.c)),
            ],
            0.02,
            None,
        )?;
        line_panel(
            &panels[2],
            "Brake demand",
            "deceleration [m/s²]",
            t_end,
            &[curve(
                "brake demand b_d (command)",
                SPEED,
                a(|x| x.brake_demand_mps2),
            )],
            0.5,
            None,
        )?;
        line_panel(
            &panels[3],
            "Lateral error from the followed path",
            "lateral error [m]",
            t_end,
            &[
                curve("of the estimate (controller)", SPEED, est_lat),
                curve("of the true pose", TRUTH, true_lat),
            ],
            0.1,
            None,
        )?;
        let mut min_curve = curve("running minimum (truth)", GREYISH, run_min);
        min_curve.dashed = true;
        line_panel(
            &panels[4],
            "Footprint clearance to the nearest obstacle (< 0: collision; axis cut at 10 m)",
            "clearance [m]",
            t_end,
            &[
                curve("static obstacles", SPEED, clear_static),
                curve("moving obstacles", TRUTH, clear_moving),
                min_curve,
                Curve {
                    label: "0 m",
                    color: BLACK,
                    dashed: true,
                    points: vec![(0.0, 0.0), (t_end, 0.0)],
                },
            ],
            1.0,
            Some(CLEARANCE_AXIS_M),
        )?;
        line_panel(
            &panels[5],
            "Controller tick time (wall clock)",
            "time [µs]",
            t_end,
            &[
                curve("whole step", SPEED, step),
                curve("of it: MPC QP solve", OTHER, qp),
            ],
            10.0,
            None,
        )?;
        methods_panel(&panels[6], t_end, &rec.states, dt)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}
