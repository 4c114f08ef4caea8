//! Pictures: a world and a trajectory as SVG, pure string building.
//!
//! Walls in dark grey (polygons and grid cells filled), the start pose as the
//! body circle with a heading tick, the goal as a cross inside its tolerance
//! circle, the path coloured by mode — blue while steering to the real
//! target, orange while steering to a virtual one — a scale bar and a title
//! with the outcome and the main metrics. World y points up; SVG y points
//! down, so every point goes through one transform.

use crate::nav::Mode;
use crate::scenario::{Scenario, ScenarioSpec};
use crate::sim::{Metrics, Outcome, Sample};
use crate::world::ObstacleSpec;
use std::fmt::Write;

/// Colour of the path while steering to the real target.
pub const REAL_COLOUR: &str = "#1f6fd1";
/// Colour of the path while steering to a virtual target.
pub const VIRTUAL_COLOUR: &str = "#e8710a";

/// A world-to-picture transform for one panel.
struct Frame {
    min_x: f64,
    max_y: f64,
    scale: f64,
    left: f64,
    top: f64,
}

impl Frame {
    fn x(&self, x: f64) -> f64 {
        self.left + (x - self.min_x) * self.scale
    }
    fn y(&self, y: f64) -> f64 {
        self.top + (self.max_y - y) * self.scale
    }
    fn len(&self, l: f64) -> f64 {
        l * self.scale
    }
}

fn extent(spec: &ScenarioSpec, scenario: &Scenario, samples: &[Sample]) -> (f64, f64, f64, f64) {
    let (mut x0, mut y0, mut x1, mut y1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    let mut add = |x: f64, y: f64, r: f64| {
        x0 = x0.min(x - r);
        y0 = y0.min(y - r);
        x1 = x1.max(x + r);
        y1 = y1.max(y + r);
    };
    if let Some((lo, hi)) = scenario.world.bounds() {
        add(lo.x, lo.y, 0.0);
        add(hi.x, hi.y, 0.0);
    }
    add(spec.start.x, spec.start.y, scenario.robot.body_radius);
    add(scenario.goal.x, scenario.goal.y, scenario.goal_tolerance);
    for s in samples {
        add(s.x, s.y, scenario.robot.body_radius);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1.0);
    (x0 - pad, y0 - pad, x1 + pad, y1 + pad)
}

/// A "nice" scale-bar length (1, 2 or 5 × 10^k metres) near a fifth of `span`.
fn nice_length(span: f64) -> f64 {
    let raw = span / 5.0;
    let k = libm::floor(libm::log10(raw));
    let base = libm::pow(10.0, k);
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * base)
        .rfind(|&l| l <= raw)
        .unwrap_or(base)
}

/// Draws one panel of `width`×`height` pixels at (`left`, `top`) into `out`.
#[allow(clippy::too_many_arguments)]
pub fn draw_panel(
    out: &mut String,
    left: f64,
    top: f64,
    width: f64,
    height: f64,
    spec: &ScenarioSpec,
    scenario: &Scenario,
    samples: &[Sample],
    caption: &str,
) {
    let caption_h = 34.0;
    let (x0, y0, x1, y1) = extent(spec, scenario, samples);
    let scale = ((width - 20.0) / (x1 - x0)).min((height - caption_h - 20.0) / (y1 - y0));
    let f = Frame {
        min_x: x0,
        max_y: y1,
        scale,
        left: left + 10.0 + ((width - 20.0) - (x1 - x0) * scale) / 2.0,
        top: top + caption_h + 10.0,
    };
    let _ = writeln!(
        out,
        r##"<rect x="{left:.1}" y="{top:.1}" width="{width:.1}" height="{height:.1}" fill="#ffffff" stroke="#d0d0d0"/>"##
    );
    for (i, line) in caption.lines().enumerate() {
        let _ = writeln!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-family="sans-serif" font-size="{}" fill="#222">{}</text>"##,
            left + 8.0,
            top + 15.0 + 14.0 * i as f64,
            if i == 0 { 13 } else { 11 },
            escape(line)
        );
    }
    // Obstacles.
    let wall = "#3c3c3c";
    for o in &spec.world.obstacles {
        match o {
            ObstacleSpec::Segment { from, to } => {
                let _ = writeln!(
                    out,
                    r#"<line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{wall}" stroke-width="3" stroke-linecap="round"/>"#,
                    f.x(from[0]),
                    f.y(from[1]),
                    f.x(to[0]),
                    f.y(to[1])
                );
            }
            ObstacleSpec::Circle { center, radius } => {
                let _ = writeln!(
                    out,
                    r#"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="{wall}"/>"#,
                    f.x(center[0]),
                    f.y(center[1]),
                    f.len(*radius)
                );
            }
            ObstacleSpec::Polygon { points } => {
                let pts: Vec<String> = points
                    .iter()
                    .map(|p| format!("{:.2},{:.2}", f.x(p[0]), f.y(p[1])))
                    .collect();
                let _ = writeln!(
                    out,
                    r#"<polygon points="{}" fill="{wall}"/>"#,
                    pts.join(" ")
                );
            }
        }
    }
    if let Some(grid) = &spec.world.grid {
        let mut d = String::new();
        for (lo, hi) in grid.rectangles() {
            let _ = write!(
                d,
                "M{:.2} {:.2}H{:.2}V{:.2}H{:.2}Z",
                f.x(lo.x),
                f.y(hi.y),
                f.x(hi.x),
                f.y(lo.y),
                f.x(lo.x)
            );
        }
        let _ = writeln!(out, r#"<path d="{d}" fill="{wall}"/>"#);
    }
    // Goal and tolerance.
    let (gx, gy) = (f.x(scenario.goal.x), f.y(scenario.goal.y));
    let _ = writeln!(
        out,
        r##"<circle cx="{gx:.2}" cy="{gy:.2}" r="{:.2}" fill="#2e9e4422" stroke="#2e9e44" stroke-dasharray="4 3"/>"##,
        f.len(scenario.goal_tolerance)
    );
    let _ = writeln!(
        out,
        r##"<path d="M{:.2} {:.2}L{:.2} {:.2}M{:.2} {:.2}L{:.2} {:.2}" stroke="#2e9e44" stroke-width="2"/>"##,
        gx - 6.0,
        gy - 6.0,
        gx + 6.0,
        gy + 6.0,
        gx - 6.0,
        gy + 6.0,
        gx + 6.0,
        gy - 6.0
    );
    // Path, one polyline per run of equal mode.
    let mut i = 0;
    while i + 1 < samples.len() {
        let mode = samples[i].mode;
        let mut j = i;
        let mut pts = format!("{:.2},{:.2}", f.x(samples[i].x), f.y(samples[i].y));
        while j + 1 < samples.len() && samples[j].mode == mode {
            j += 1;
            let _ = write!(pts, " {:.2},{:.2}", f.x(samples[j].x), f.y(samples[j].y));
        }
        let colour = if mode == Mode::Real {
            REAL_COLOUR
        } else {
            VIRTUAL_COLOUR
        };
        let _ = writeln!(
            out,
            r#"<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="2" stroke-linejoin="round"/>"#
        );
        i = j;
    }
    // Start pose.
    let (sx, sy) = (f.x(spec.start.x), f.y(spec.start.y));
    let r = f.len(scenario.robot.body_radius);
    let (sn, cs) = crate::geometry::sin_cos(scenario.start.theta);
    let _ = writeln!(
        out,
        r##"<circle cx="{sx:.2}" cy="{sy:.2}" r="{r:.2}" fill="none" stroke="#7a3db8" stroke-width="1.5"/><line x1="{sx:.2}" y1="{sy:.2}" x2="{:.2}" y2="{:.2}" stroke="#7a3db8" stroke-width="2"/>"##,
        sx + r * 1.6 * cs,
        sy - r * 1.6 * sn
    );
    // Scale bar, bottom left.
    let bar = nice_length(x1 - x0);
    let (bx, by) = (left + 14.0, top + height - 12.0);
    let _ = writeln!(
        out,
        r##"<path d="M{bx:.1} {:.1}V{by:.1}H{:.1}V{:.1}" fill="none" stroke="#222" stroke-width="1.5"/><text x="{:.1}" y="{:.1}" font-family="sans-serif" font-size="10" fill="#222">{} m</text>"##,
        by - 4.0,
        bx + f.len(bar),
        by - 4.0,
        bx + f.len(bar) + 4.0,
        by,
        bar
    );
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// One caption: the name, the outcome and the main metrics.
pub fn caption(name: &str, outcome: Option<Outcome>, metrics: &Metrics) -> String {
    let outcome = outcome.map_or("stopped", |o| o.as_str());
    format!(
        "{name}: {outcome}\n{:.0} s · {:.2} m · turned {:.0}° · min clearance {:.2} m · {} virtual",
        metrics.time_s,
        metrics.path_length_m,
        crate::geometry::to_deg(metrics.total_turn_rad),
        metrics.min_clearance_m,
        metrics.virtual_episodes
    )
}

/// A whole SVG document for one run. `title` defaults to the scenario's name.
pub fn render_svg(
    spec: &ScenarioSpec,
    scenario: &Scenario,
    samples: &[Sample],
    outcome: Option<Outcome>,
    metrics: &Metrics,
    title: Option<&str>,
) -> String {
    let (w, h) = (640.0, 640.0);
    let name = title.or(spec.name.as_deref()).unwrap_or("scenario");
    let mut out = String::with_capacity(64 * 1024);
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#
    );
    let _ = writeln!(
        out,
        "<title>{}</title>",
        escape(&caption(name, outcome, metrics)).replace('\n', " — ")
    );
    draw_panel(
        &mut out,
        0.0,
        0.0,
        w,
        h,
        spec,
        scenario,
        samples,
        &caption(name, outcome, metrics),
    );
    let _ = writeln!(
        out,
        r#"<text x="{:.0}" y="{:.0}" font-family="sans-serif" font-size="10" text-anchor="end"><tspan fill="{REAL_COLOUR}">— real target</tspan> <tspan fill="{VIRTUAL_COLOUR}">— virtual target</tspan></text>"#,
        w - 10.0,
        h - 12.0
    );
    out.push_str("</svg>\n");
    out
}

/// One panel of a grid picture.
pub struct GridCell<'a> {
    /// The scenario as written.
    pub spec: &'a ScenarioSpec,
    /// The built scenario.
    pub scenario: &'a Scenario,
    /// The run's samples.
    pub samples: &'a [Sample],
    /// Two lines: a title and a metrics line.
    pub caption: String,
}

/// A grid of panels, `columns` wide, filled row by row (a comparison: rows
/// are scenarios, columns controllers).
pub fn render_grid(cells: &[GridCell<'_>], columns: usize) -> String {
    let columns = columns.max(1);
    let rows = cells.len().div_ceil(columns).max(1);
    let (pw, ph) = (360.0, 380.0);
    let (w, h) = (pw * columns as f64, ph * rows as f64 + 24.0);
    let mut out = String::with_capacity(64 * 1024 * cells.len().max(1));
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#
    );
    for (i, cell) in cells.iter().enumerate() {
        let (r, c) = (i / columns, i % columns);
        draw_panel(
            &mut out,
            c as f64 * pw,
            r as f64 * ph,
            pw,
            ph,
            cell.spec,
            cell.scenario,
            cell.samples,
            &cell.caption,
        );
    }
    let _ = writeln!(
        out,
        r#"<text x="{:.0}" y="{:.0}" font-family="sans-serif" font-size="11" text-anchor="end"><tspan fill="{REAL_COLOUR}">— real target</tspan> <tspan fill="{VIRTUAL_COLOUR}">— virtual target / wall following</tspan></text>"#,
        w - 10.0,
        h - 8.0
    );
    out.push_str("</svg>\n");
    out
}
