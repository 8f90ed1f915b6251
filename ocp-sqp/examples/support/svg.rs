//! A tiny SVG line-plot writer shared by the examples (no plotting dependency).
#![allow(dead_code)]

use std::fmt::Write;

/// One polyline: points in data coordinates, a colour and a label.
pub struct Series<'a> {
    pub points: Vec<(f64, f64)>,
    pub color: &'a str,
    pub label: &'a str,
}

/// A filled circle in data coordinates.
pub struct Circle {
    pub center: (f64, f64),
    pub radius: f64,
}

/// Writes `svg` to `path` and says so; a folder that cannot be written is reported on standard
/// error (the solve's results are printed either way), not a panic.
pub fn save(path: &str, svg: String) {
    match std::fs::write(path, svg) {
        Ok(()) => println!("wrote {path}"),
        Err(e) => eprintln!("could not write {path} into the current folder: {e}"),
    }
}

/// Writes a plot with equal or free axis scaling to an SVG string.
pub fn plot(title: &str, series: &[Series], circles: &[Circle], equal_axes: bool) -> String {
    let (w, h, m) = (640.0, 420.0, 50.0);
    let mut xs: Vec<f64> = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .collect();
    let mut ys: Vec<f64> = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .collect();
    for c in circles {
        xs.extend([c.center.0 - c.radius, c.center.0 + c.radius]);
        ys.extend([c.center.1 - c.radius, c.center.1 + c.radius]);
    }
    let (mut x0, mut x1) = (
        xs.iter().cloned().fold(f64::INFINITY, f64::min),
        xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
    );
    let (mut y0, mut y1) = (
        ys.iter().cloned().fold(f64::INFINITY, f64::min),
        ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
    );
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-9 {
        y1 = y0 + 1.0;
    }
    let pad = 0.05;
    let (dx, dy) = (x1 - x0, y1 - y0);
    x0 -= pad * dx;
    x1 += pad * dx;
    y0 -= pad * dy;
    y1 += pad * dy;
    let (mut sx, mut sy) = ((w - 2.0 * m) / (x1 - x0), (h - 2.0 * m) / (y1 - y0));
    if equal_axes {
        let s = sx.min(sy);
        sx = s;
        sy = s;
    }
    let px = |x: f64| m + (x - x0) * sx;
    let py = |y: f64| h - m - (y - y0) * sy;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        out,
        r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="20" text-anchor="middle" font-size="14">{title}</text>"#,
        w / 2.0
    );
    let _ = writeln!(
        out,
        r#"<line x1="{m}" y1="{}" x2="{}" y2="{}" stroke="black"/><line x1="{m}" y1="{}" x2="{m}" y2="{m}" stroke="black"/>"#,
        h - m,
        w - m,
        h - m,
        h - m
    );
    for i in 0..=4 {
        let xv = x0 + (x1 - x0) * i as f64 / 4.0;
        let yv = y0 + (y1 - y0) * i as f64 / 4.0;
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{}" text-anchor="middle">{xv:.2}</text><text x="{}" y="{:.1}" text-anchor="end">{yv:.2}</text>"#,
            px(xv),
            h - m + 16.0,
            m - 4.0,
            py(yv)
        );
    }
    for c in circles {
        let _ = writeln!(
            out,
            r##"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="#d33" fill-opacity="0.3" stroke="#a00"/>"##,
            px(c.center.0),
            py(c.center.1),
            c.radius * sx
        );
    }
    for (i, s) in series.iter().enumerate() {
        let pts: Vec<String> = s
            .points
            .iter()
            .map(|&(x, y)| format!("{:.2},{:.2}", px(x), py(y)))
            .collect();
        let _ = writeln!(
            out,
            r#"<polyline fill="none" stroke="{}" stroke-width="2" points="{}"/>"#,
            s.color,
            pts.join(" ")
        );
        let _ = writeln!(
            out,
            r#"<text x="{}" y="{}" fill="{}">{}</text>"#,
            w - m - 150.0,
            m + 16.0 * i as f64,
            s.color,
            s.label
        );
    }
    out.push_str("</svg>\n");
    out
}
