//! Minimal SVG charts for the benchmark report: grouped bars and log–log scatter panels.

use std::fmt::Write;

const W: f64 = 760.0;
const PALETTE: [&str; 6] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Bars grouped by `groups` (x axis), one bar per series; `values[g][s]` (NaN: no bar).
pub fn grouped_bars(
    title: &str,
    y_label: &str,
    groups: &[String],
    series: &[String],
    values: &[Vec<f64>],
) -> String {
    let (h, left, bottom, top) = (380.0, 70.0, 60.0, 40.0);
    let max = values
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |a, &b| a.max(b))
        .max(1e-9);
    let plot_w = W - left - 20.0;
    let plot_h = h - bottom - top;
    let gw = plot_w / groups.len().max(1) as f64;
    let bw = gw * 0.8 / series.len().max(1) as f64;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(
        s,
        r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
        W / 2.0,
        esc(title)
    );
    for i in 0..=4 {
        let v = max * i as f64 / 4.0;
        let y = top + plot_h - plot_h * i as f64 / 4.0;
        let _ = write!(
            s,
            r##"<line x1="{left}" x2="{}" y1="{y}" y2="{y}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{:.2}</text>"##,
            W - 20.0,
            left - 6.0,
            y + 4.0,
            v
        );
    }
    let _ = write!(
        s,
        r#"<text transform="translate(16,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
        top + plot_h / 2.0,
        esc(y_label)
    );
    for (g, name) in groups.iter().enumerate() {
        let x0 = left + g as f64 * gw + gw * 0.1;
        for (k, v) in values[g].iter().enumerate() {
            if !v.is_finite() {
                continue;
            }
            let bh = plot_h * v / max;
            let _ = write!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{}"><title>{}: {:.3}</title></rect>"#,
                x0 + k as f64 * bw,
                top + plot_h - bh,
                bw * 0.9,
                bh,
                PALETTE[k % PALETTE.len()],
                esc(&series[k]),
                v
            );
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="10">{:.2}</text>"#,
                x0 + (k as f64 + 0.45) * bw,
                top + plot_h - bh - 3.0,
                v
            );
        }
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{}" text-anchor="middle">{}</text>"#,
            left + (g as f64 + 0.5) * gw,
            h - bottom + 18.0,
            esc(name)
        );
    }
    for (k, name) in series.iter().enumerate() {
        let x = left + k as f64 * 180.0;
        let _ = write!(
            s,
            r#"<rect x="{x}" y="{}" width="12" height="12" fill="{}"/><text x="{}" y="{}">{}</text>"#,
            h - 22.0,
            PALETTE[k % PALETTE.len()],
            x + 16.0,
            h - 12.0,
            esc(name)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// A point of a scatter panel: x, y (both > 0), label, and whether it is Pareto-optimal.
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub label: String,
    pub series: usize,
    pub pareto: bool,
}

/// One log–log scatter panel per entry of `panels` (title, points), stacked vertically.
pub fn scatter_panels(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[String],
    panels: &[(String, Vec<Point>)],
) -> String {
    let (ph, left, top) = (300.0, 80.0, 40.0);
    let h = top + panels.len() as f64 * (ph + 30.0) + 30.0;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(
        s,
        r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
        W / 2.0,
        esc(title)
    );
    for (k, name) in series.iter().enumerate() {
        let x = left + k as f64 * 170.0;
        let _ = write!(
            s,
            r#"<circle cx="{x}" cy="34" r="5" fill="{}"/><text x="{}" y="38">{}</text>"#,
            PALETTE[k % PALETTE.len()],
            x + 9.0,
            esc(name)
        );
    }
    // The Pareto marks' key, after the series.
    let x = left + series.len() as f64 * 170.0;
    let _ = write!(
        s,
        r##"<circle cx="{x}" cy="34" r="6" fill="white" stroke="black" stroke-width="1.5"/><line x1="{}" x2="{}" y1="34" y2="34" stroke="#888" stroke-dasharray="4 3"/><text x="{}" y="38">Pareto-best (no point faster and more accurate)</text>"##,
        x + 8.0,
        x + 28.0,
        x + 32.0
    );
    for (p, (name, pts)) in panels.iter().enumerate() {
        let y0 = top + 20.0 + p as f64 * (ph + 30.0);
        let pw = W - left - 30.0;
        let inner = ph - 50.0;
        let good: Vec<&Point> = pts
            .iter()
            .filter(|q| q.x > 0.0 && q.y > 0.0 && q.x.is_finite() && q.y.is_finite())
            .collect();
        let lx = |v: f64| v.log10();
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for q in &good {
            xmin = xmin.min(lx(q.x));
            xmax = xmax.max(lx(q.x));
            ymin = ymin.min(lx(q.y));
            ymax = ymax.max(lx(q.y));
        }
        if good.is_empty() {
            (xmin, xmax, ymin, ymax) = (0.0, 1.0, 0.0, 1.0);
        }
        let (xmin, xmax) = (xmin.floor(), xmax.ceil().max(xmin.floor() + 1.0));
        let (ymin, ymax) = (ymin.floor(), ymax.ceil().max(ymin.floor() + 1.0));
        let px = |v: f64| left + (lx(v) - xmin) / (xmax - xmin) * pw;
        let py = |v: f64| y0 + 20.0 + inner - (lx(v) - ymin) / (ymax - ymin) * inner;
        let _ = write!(
            s,
            r##"<text x="{left}" y="{}" font-size="13" font-weight="bold">{}</text><rect x="{left}" y="{}" width="{pw}" height="{inner}" fill="none" stroke="#999"/>"##,
            y0 + 12.0,
            esc(name),
            y0 + 20.0
        );
        for e in xmin as i32..=xmax as i32 {
            let x = left + (e as f64 - xmin) / (xmax - xmin) * pw;
            let _ = write!(
                s,
                r##"<line x1="{x}" x2="{x}" y1="{}" y2="{}" stroke="#eee"/><text x="{x}" y="{}" text-anchor="middle">1e{e}</text>"##,
                y0 + 20.0,
                y0 + 20.0 + inner,
                y0 + 34.0 + inner
            );
        }
        for e in ymin as i32..=ymax as i32 {
            let y = y0 + 20.0 + inner - (e as f64 - ymin) / (ymax - ymin) * inner;
            let _ = write!(
                s,
                r##"<line x1="{left}" x2="{}" y1="{y}" y2="{y}" stroke="#eee"/><text x="{}" y="{}" text-anchor="end">1e{e}</text>"##,
                left + pw,
                left - 4.0,
                y + 4.0
            );
        }
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            left + pw / 2.0,
            y0 + 48.0 + inner,
            esc(x_label)
        );
        let _ = write!(
            s,
            r#"<text transform="translate(18,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            y0 + 20.0 + inner / 2.0,
            esc(y_label)
        );
        let mut front: Vec<&&Point> = good.iter().filter(|q| q.pareto).collect();
        front.sort_by(|a, b| a.x.total_cmp(&b.x));
        if front.len() > 1 {
            let path: Vec<String> = front
                .iter()
                .map(|q| format!("{:.1},{:.1}", px(q.x), py(q.y)))
                .collect();
            let _ = write!(
                s,
                r##"<polyline points="{}" fill="none" stroke="#888" stroke-dasharray="4 3"/>"##,
                path.join(" ")
            );
        }
        for q in &good {
            let _ = write!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="{}" fill="{}" stroke="black" stroke-width="{}"><title>{}</title></circle>"#,
                px(q.x),
                py(q.y),
                if q.pareto { 6 } else { 4 },
                PALETTE[q.series % PALETTE.len()],
                if q.pareto { 1.5 } else { 0.0 },
                esc(&q.label)
            );
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{:.1}" font-size="9">{}</text>"#,
                px(q.x) + 7.0,
                py(q.y) - 5.0,
                esc(&q.label)
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

/// Marks the points no other point beats in both x and y (smaller is better in both).
pub fn mark_pareto(points: &mut [Point]) {
    let snapshot: Vec<(f64, f64)> = points.iter().map(|p| (p.x, p.y)).collect();
    for p in points.iter_mut() {
        p.pareto = !snapshot
            .iter()
            .any(|&(x, y)| x <= p.x && y <= p.y && (x < p.x || y < p.y));
    }
}
