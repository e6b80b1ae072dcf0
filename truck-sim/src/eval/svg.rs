//! `trajectory.svg` of a run: the map, the obstacles (moving ones with their tracks), every
//! planned path, the executed true path and the truck's footprint every few seconds.

use super::RunRecord;
use config::Loaded;
use std::fmt::Write as _;

/// `trajectory.svg`: map bounds, obstacles (moving ones with their tracks), planned paths, the
/// executed true path and the truck's footprint every few seconds.
pub fn trajectory_svg(loaded: &Loaded, rec: &RunRecord) -> String {
    let m = &loaded.scenario.map;
    let w_m = m.x_max - m.x_min;
    let h_m = m.y_max - m.y_min;
    let scale = 1000.0 / w_m.max(h_m);
    let (w, h) = (w_m * scale + 40.0, h_m * scale + 80.0);
    let px = |x: f64| (x - m.x_min) * scale + 20.0;
    let py = |y: f64| (m.y_max - y) * scale + 20.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="14">"#
    );
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#fafafa" stroke="#333"/>"##,
        px(m.x_min),
        py(m.y_max),
        w_m * scale,
        h_m * scale
    );
    for o in &loaded.scenario.static_obstacles {
        let _ = writeln!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#999" stroke="#444"/>"##,
            px(o.x),
            py(o.y),
            o.radius * scale
        );
    }
    // Moving obstacles: their tracks and last positions.
    let n_moving = loaded.scenario.moving_obstacles.len();
    let first_moving = loaded.scenario.static_obstacles.len() as u32;
    for k in 0..n_moving as u32 {
        let id = first_moving + k;
        let pts: Vec<String> = rec
            .moving
            .iter()
            .filter(|(i, _, _)| *i == id)
            .map(|(_, x, y)| format!("{:.1},{:.1}", px(*x), py(*y)))
            .collect();
        if let Some(last) = pts.last() {
            let _ = writeln!(
                s,
                r##"<polyline points="{}" fill="none" stroke="#d62728" stroke-dasharray="4 3"/>"##,
                pts.join(" ")
            );
            let (cx, cy) = last.split_once(',').unwrap_or(("0", "0"));
            let r = loaded.scenario.moving_obstacles[k as usize].radius * scale;
            let _ = writeln!(
                s,
                r##"<circle cx="{cx}" cy="{cy}" r="{r:.1}" fill="#d6272855" stroke="#d62728"/>"##
            );
        }
    }
    let colours = [
        "#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    ];
    for (i, p) in rec.paths.iter().enumerate() {
        let pts: Vec<String> = p
            .iter()
            .map(|(x, y)| format!("{:.1},{:.1}", px(*x), py(*y)))
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.5" stroke-dasharray="6 4" opacity="0.8"/>"#,
            pts.join(" "),
            colours[i % colours.len()]
        );
    }
    // Footprint every 3 s.
    let fp = loaded.params.vehicle.footprint();
    let every = (3.0 * loaded.params.controller.rate_hz) as usize;
    for p in rec.truth.iter().step_by(every.max(1)) {
        let (sn, cs) = p.psi.sin_cos();
        let corners = [
            (fp.front_m, fp.half_width_m),
            (fp.front_m, -fp.half_width_m),
            (-fp.rear_m, -fp.half_width_m),
            (-fp.rear_m, fp.half_width_m),
        ];
        let pts: Vec<String> = corners
            .iter()
            .map(|(a, b)| {
                let x = p.x + a * cs - b * sn;
                let y = p.y + a * sn + b * cs;
                format!("{:.1},{:.1}", px(x), py(y))
            })
            .collect();
        let _ = writeln!(
            s,
            r##"<polygon points="{}" fill="#ff7f0e33" stroke="#ff7f0e"/>"##,
            pts.join(" ")
        );
    }
    let pts: Vec<String> = rec
        .truth
        .iter()
        .map(|p| format!("{:.1},{:.1}", px(p.x), py(p.y)))
        .collect();
    let _ = writeln!(
        s,
        r##"<polyline points="{}" fill="none" stroke="#000" stroke-width="2"/>"##,
        pts.join(" ")
    );
    let g = &loaded.scenario.goal;
    let st = &loaded.scenario.start;
    let _ = writeln!(
        s,
        r##"<circle cx="{:.1}" cy="{:.1}" r="5" fill="#2ca02c"/><circle cx="{:.1}" cy="{:.1}" r="5" fill="#1f77b4"/>"##,
        px(st.x),
        py(st.y),
        px(g.x),
        py(g.y)
    );
    // Where the safety supervisor started a stop: a magenta cross.
    for &(x, y, _) in &rec.supervisor_marks {
        let (cx, cy) = (px(x), py(y));
        let _ = writeln!(
            s,
            r##"<path d="M{:.1},{:.1} l12,12 m0,-12 l-12,12" stroke="#d62ad6" stroke-width="3"/>"##,
            cx - 6.0,
            cy - 6.0
        );
    }
    let _ = writeln!(
        s,
        r##"<text x="20" y="{:.0}">{}: black executed (true) path, orange footprint every 3 s, dashed planned paths, magenta cross a supervisor stop,</text>"##,
        h - 38.0,
        loaded.scenario.name
    );
    let _ = writeln!(
        s,
        r##"<text x="20" y="{:.0}">grey static obstacles, red moving obstacles and their tracks, green start, blue goal; 1 m = {:.1} px</text>"##,
        h - 18.0,
        scale
    );
    s.push_str("</svg>\n");
    s
}
