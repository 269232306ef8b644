//! A small SVG chart writer: panels in a grid, each with a title, labelled axes, ticks, a legend
//! whose samples match the series' styles, and series drawn as lines, markers, stems, bars, filled
//! bands or reference lines (limits, tolerances, markers in time). No fonts or dependencies; text
//! is SVG text.
//!
//! Honesty rules the writer enforces: a line is clipped to the plot area where it leaves it (the
//! part outside is not drawn, and no chord joins the point where it left to the point where it
//! came back); a non-finite sample (or a non-positive one on a logarithmic axis) breaks the line.

use std::fmt::Write;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Solid line.
    Line,
    /// Dashed line.
    Dashed,
    /// Dotted line.
    Dotted,
    /// Filled circles.
    Points,
    /// Crosses (x).
    Crosses,
    /// Open squares.
    Squares,
    /// Open circles (rings around a point, e.g. a requested pole).
    Rings,
    /// A vertical stem from 0 to each value, with a circle on top (impulses).
    Stems,
    /// Histogram bars centred on each `x`, from 0 to `y`.
    Bars,
    /// A filled polygon through the points (a band: see [`Series::band`]).
    Band,
    /// A horizontal line across the panel at each `y` (`x` is ignored): limits, tolerances.
    HLine,
    /// A vertical line across the panel at each `x` (`y` is ignored): events in time.
    VLine,
}

impl Style {
    fn dash(self) -> &'static str {
        match self {
            Style::Dashed => r#" stroke-dasharray="6 4""#,
            Style::Dotted => r#" stroke-dasharray="1.5 3""#,
            Style::HLine | Style::VLine => r#" stroke-dasharray="8 3 2 3""#,
            _ => "",
        }
    }
}

/// One data series.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text (an empty name keeps the series out of the legend).
    pub name: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
    /// Drawing style.
    pub style: Style,
    /// Palette index; `None` takes the series' position in the chart.
    pub color: Option<usize>,
}

impl Series {
    /// A series.
    pub fn new(name: impl Into<String>, x: Vec<f64>, y: Vec<f64>, style: Style) -> Self {
        Series {
            name: name.into(),
            x,
            y,
            style,
            color: None,
        }
    }

    /// The band between `lower` and `upper` over `x`, as one filled polygon.
    pub fn band(name: impl Into<String>, x: &[f64], lower: &[f64], upper: &[f64]) -> Self {
        let n = x.len().min(lower.len()).min(upper.len());
        let mut px = Vec::with_capacity(2 * n);
        let mut py = Vec::with_capacity(2 * n);
        px.extend_from_slice(&x[..n]);
        py.extend_from_slice(&upper[..n]);
        px.extend(x[..n].iter().rev());
        py.extend(lower[..n].iter().rev());
        Series::new(name, px, py, Style::Band)
    }

    /// Horizontal reference lines at `values` (limits, tolerances).
    pub fn hlines(name: impl Into<String>, values: Vec<f64>) -> Self {
        Series::new(name, vec![0.0; values.len()], values, Style::HLine)
    }

    /// Vertical reference lines at `values` (events in time).
    pub fn vlines(name: impl Into<String>, values: Vec<f64>) -> Self {
        Series::new(name, values.clone(), vec![0.0; values.len()], Style::VLine)
    }

    /// The same series in palette colour `k`.
    pub fn color(mut self, k: usize) -> Self {
        self.color = Some(k);
        self
    }
}

/// A circle in data coordinates.
#[derive(Debug, Clone, Default)]
pub struct Circle {
    /// Centre.
    pub center: [f64; 2],
    /// Radius.
    pub radius: f64,
    /// Legend text (empty: not in the legend).
    pub label: String,
}

/// Where a panel's legend goes (inside the plot area).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendAt {
    /// Top right corner.
    #[default]
    TopRight,
    /// Top left corner.
    TopLeft,
    /// Bottom right corner.
    BottomRight,
    /// Bottom left corner.
    BottomLeft,
    /// No legend.
    Off,
}

/// One panel.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// Title above the panel.
    pub title: String,
    /// Label of the x axis: quantity and unit, e.g. `time (s)`.
    pub x_label: String,
    /// Label of the y axis: quantity and unit.
    pub y_label: String,
    /// Series.
    pub series: Vec<Series>,
    /// Circles (dashed grey).
    pub circles: Vec<Circle>,
    /// Same scale on both axes (paths in the plane).
    pub equal_aspect: bool,
    /// Fixed x range (the viewport); `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (the viewport); `None` fits the data.
    pub y_range: Option<(f64, f64)>,
    /// Logarithmic y axis (non-positive values are not drawn).
    pub y_log: bool,
    /// Legend position.
    pub legend: LegendAt,
}

/// Colour of palette entry `k` (what [`Series::color`] selects).
pub const PALETTE: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];
/// Points drawn per series at most; longer series are thinned by a stride.
const MAX_POINTS: usize = 2500;
/// Margins of a panel around its plot area: left, right, top, bottom (px).
const MARGIN: (f64, f64, f64, f64) = (72.0, 16.0, 30.0, 46.0);

/// Render panels stacked vertically, each `width` x `panel_height` pixels.
pub fn render(charts: &[Chart], width: f64, panel_height: f64) -> String {
    render_grid(charts, 1, width, panel_height)
}

/// Render panels in a grid of `columns` columns (filled row by row), each panel
/// `panel_width` x `panel_height` pixels.
pub fn render_grid(
    charts: &[Chart],
    columns: usize,
    panel_width: f64,
    panel_height: f64,
) -> String {
    let columns = columns.clamp(1, charts.len().max(1));
    let rows = charts.len().div_ceil(columns).max(1);
    let (width, height) = (panel_width * columns as f64, panel_height * rows as f64);
    let label = charts
        .iter()
        .map(|c| c.title.as_str())
        .collect::<Vec<_>>()
        .join("; ");
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12" role="img" aria-label="{}"><title>{}</title><rect width="100%" height="100%" fill="white"/>"#,
        esc(&label),
        esc(&label)
    );
    if charts.is_empty() {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" class="title">No data to plot</text>"#,
            width / 2.0,
            height / 2.0
        );
    }
    for (i, c) in charts.iter().enumerate() {
        let (col, row) = (i % columns, i / columns);
        let frame = Frame {
            x0: col as f64 * panel_width,
            y0: row as f64 * panel_height,
            w: panel_width,
            h: panel_height,
        };
        panel(&mut s, c, i, frame);
    }
    s.push_str("</svg>\n");
    s
}

#[derive(Clone, Copy)]
struct Frame {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
}

/// Data ranges of a chart's series and circles, in axis coordinates (log10 of y on a log axis).
fn data_range(c: &Chart) -> ([f64; 2], [f64; 2]) {
    let mut xr = [f64::INFINITY, f64::NEG_INFINITY];
    let mut yr = [f64::INFINITY, f64::NEG_INFINITY];
    let grow = |r: &mut [f64; 2], v: f64| {
        if v.is_finite() {
            r[0] = r[0].min(v);
            r[1] = r[1].max(v);
        }
    };
    for ser in &c.series {
        let ty = |y: f64| axis_y(c.y_log, y);
        match ser.style {
            Style::HLine => ser.y.iter().for_each(|&y| grow(&mut yr, ty(y))),
            Style::VLine => ser.x.iter().for_each(|&x| grow(&mut xr, x)),
            _ => {
                for (&x, &y) in ser.x.iter().zip(&ser.y) {
                    if x.is_finite() && ty(y).is_finite() {
                        grow(&mut xr, x);
                        grow(&mut yr, ty(y));
                    }
                }
                if matches!(ser.style, Style::Bars | Style::Stems) && !c.y_log {
                    grow(&mut yr, 0.0);
                }
                if ser.style == Style::Bars {
                    let w = bar_width(&ser.x);
                    ser.x.iter().for_each(|&x| {
                        grow(&mut xr, x - w / 2.0);
                        grow(&mut xr, x + w / 2.0)
                    });
                }
            }
        }
    }
    for ci in &c.circles {
        grow(&mut xr, ci.center[0] - ci.radius);
        grow(&mut xr, ci.center[0] + ci.radius);
        grow(&mut yr, ci.center[1] - ci.radius);
        grow(&mut yr, ci.center[1] + ci.radius);
    }
    (xr, yr)
}

fn axis_y(log: bool, y: f64) -> f64 {
    if !log {
        y
    } else if y > 0.0 {
        y.log10()
    } else {
        f64::NAN
    }
}

/// Width of histogram bars: the smallest spacing of the centres (1 for a single bar).
fn bar_width(x: &[f64]) -> f64 {
    let mut v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let w = v
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if w.is_finite() {
        w
    } else {
        1.0
    }
}

fn padded(r: [f64; 2]) -> (f64, f64) {
    if !r[0].is_finite() {
        return (0.0, 1.0);
    }
    let d = if r[1] - r[0] > 1e-300 {
        r[1] - r[0]
    } else {
        r[0].abs().max(1.0) * 1e-3
    };
    (r[0] - 0.05 * d, r[1] + 0.05 * d)
}

fn panel(s: &mut String, c: &Chart, index: usize, f: Frame) {
    let (ml, mr, mt, mb) = MARGIN;
    let (pw, ph) = ((f.w - ml - mr).max(10.0), (f.h - mt - mb).max(10.0));
    let (left, top) = (f.x0 + ml, f.y0 + mt);
    let (xr, yr) = data_range(c);
    let (mut xmin, mut xmax) = match c.x_range {
        Some((a, b)) if a.is_finite() && b.is_finite() && b > a => (a, b),
        _ => padded(xr),
    };
    let (mut ymin, mut ymax) = match c.y_range {
        Some((a, b)) if c.y_log && a > 0.0 && b > a && b.is_finite() => (a.log10(), b.log10()),
        Some((a, b)) if !c.y_log && a.is_finite() && b.is_finite() && b > a => (a, b),
        _ => padded(yr),
    };
    if c.equal_aspect && !c.y_log {
        let (sx, sy) = ((xmax - xmin) / pw, (ymax - ymin) / ph);
        let sc = sx.max(sy);
        let (cx, cy) = (0.5 * (xmin + xmax), 0.5 * (ymin + ymax));
        (xmin, xmax) = (cx - 0.5 * sc * pw, cx + 0.5 * sc * pw);
        (ymin, ymax) = (cy - 0.5 * sc * ph, cy + 0.5 * sc * ph);
    }
    let map = Map {
        xmin,
        xmax,
        ymin,
        ymax,
        left,
        top,
        pw,
        ph,
        log: c.y_log,
    };
    // A long title is set smaller to fit its panel (bold 14 px is about 7.8 px a character).
    let fit = (f.w - ml - mr + 40.0) / (7.8 * c.title.chars().count().max(1) as f64);
    let _ = write!(
        s,
        r##"<text x="{:.1}" y="{:.1}" font-size="{:.1}" font-weight="bold" class="title">{}</text>"##,
        f.x0 + ml - 40.0,
        f.y0 + 20.0,
        (14.0 * fit).clamp(9.0, 14.0),
        esc(&c.title)
    );
    let _ = write!(
        s,
        r##"<rect x="{left:.1}" y="{top:.1}" width="{pw:.1}" height="{ph:.1}" fill="none" stroke="#444"/>"##
    );
    for t in ticks(xmin, xmax) {
        let x = map.px(t);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{top:.1}" x2="{x:.1}" y2="{:.1}" stroke="#e2e2e2"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            top + ph,
            top + ph + 15.0,
            fmt_tick(t)
        );
    }
    let yticks = if c.y_log {
        log_ticks(ymin, ymax)
    } else {
        ticks(ymin, ymax)
    };
    for t in yticks {
        let y = top + ph - (t - ymin) / (ymax - ymin) * ph;
        let text = if c.y_log {
            fmt_tick(10f64.powf(t))
        } else {
            fmt_tick(t)
        };
        let _ = write!(
            s,
            r##"<line x1="{left:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e2e2e2"/><text x="{:.1}" y="{:.1}" text-anchor="end">{text}</text>"##,
            left + pw,
            left - 5.0,
            y + 4.0,
        );
    }
    let _ = write!(
        s,
        r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" class="xlabel">{}</text>"##,
        left + pw / 2.0,
        f.y0 + f.h - 10.0,
        esc(&c.x_label)
    );
    let _ = write!(
        s,
        r##"<text transform="translate({:.1},{:.1}) rotate(-90)" text-anchor="middle" class="ylabel">{}</text>"##,
        f.x0 + 16.0,
        top + ph / 2.0,
        esc(&c.y_label)
    );
    let _ = write!(
        s,
        r##"<clipPath id="plot-area-{index}"><rect x="{left:.1}" y="{top:.1}" width="{pw:.1}" height="{ph:.1}"/></clipPath><g clip-path="url(#plot-area-{index})">"##
    );
    for ci in &c.circles {
        let rx = ci.radius / (xmax - xmin) * pw;
        let ry = ci.radius / (ymax - ymin) * ph;
        let _ = write!(
            s,
            r##"<ellipse cx="{:.1}" cy="{:.1}" rx="{rx:.1}" ry="{ry:.1}" fill="none" stroke="#888" stroke-dasharray="4 3"/>"##,
            map.px(ci.center[0]),
            map.py(ci.center[1])
        );
    }
    for (k, ser) in c.series.iter().enumerate() {
        draw_series(s, ser, color_of(ser, k), &map);
    }
    s.push_str("</g>");
    legend(s, c, &map);
}

fn color_of(ser: &Series, k: usize) -> &'static str {
    PALETTE[ser.color.unwrap_or(k) % PALETTE.len()]
}

/// Data to pixel coordinates of one panel.
struct Map {
    xmin: f64,
    xmax: f64,
    ymin: f64,
    ymax: f64,
    left: f64,
    top: f64,
    pw: f64,
    ph: f64,
    log: bool,
}

impl Map {
    fn px(&self, x: f64) -> f64 {
        self.left + (x - self.xmin) / (self.xmax - self.xmin) * self.pw
    }
    /// Pixel row of data value `y` (NaN where a log axis cannot show it).
    fn py(&self, y: f64) -> f64 {
        let a = axis_y(self.log, y);
        self.top + self.ph - (a - self.ymin) / (self.ymax - self.ymin) * self.ph
    }
    /// The plot area grown by `m` pixels: the clipping window of lines.
    fn window(&self, m: f64) -> [f64; 4] {
        [
            self.left - m,
            self.top - m,
            self.left + self.pw + m,
            self.top + self.ph + m,
        ]
    }
    fn inside(&self, (x, y): (f64, f64)) -> bool {
        let w = self.window(4.0);
        x >= w[0] && x <= w[2] && y >= w[1] && y <= w[3]
    }
}

/// The part of the segment `a`-`b` inside the window `[x0, y0, x1, y1]` (Liang-Barsky), if any.
fn clip_segment(a: (f64, f64), b: (f64, f64), w: [f64; 4]) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - w[0]),
        (dx, w[2] - a.0),
        (-dy, a.1 - w[1]),
        (dy, w[3] - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// SVG path data of a polyline clipped to `window`: a new subpath (`M`) wherever the line comes
/// back into the window or resumes after a non-finite point; never a segment outside it.
fn clipped_path(pts: &[(f64, f64)], window: [f64; 4]) -> String {
    let mut d = String::with_capacity(pts.len() * 14);
    let mut pen: Option<(f64, f64)> = None;
    for pair in pts.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let finite = a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite();
        let Some((p, q)) = clip_segment(a, b, window).filter(|_| finite) else {
            pen = None;
            continue;
        };
        if pen != Some(p) {
            let _ = write!(
                d,
                "{}M{:.1},{:.1}",
                if d.is_empty() { "" } else { " " },
                p.0,
                p.1
            );
        }
        let _ = write!(d, " L{:.1},{:.1}", q.0, q.1);
        pen = (q == b).then_some(q);
    }
    d
}

fn marker(s: &mut String, style: Style, (x, y): (f64, f64), color: &str) {
    match style {
        Style::Crosses => {
            let _ = write!(
                s,
                r##"<path d="M{:.1},{:.1} L{:.1},{:.1} M{:.1},{:.1} L{:.1},{:.1}" stroke="{color}" stroke-width="2"/>"##,
                x - 4.0,
                y - 4.0,
                x + 4.0,
                y + 4.0,
                x - 4.0,
                y + 4.0,
                x + 4.0,
                y - 4.0
            );
        }
        Style::Squares => {
            let _ = write!(
                s,
                r##"<rect x="{:.1}" y="{:.1}" width="8" height="8" fill="none" stroke="{color}" stroke-width="1.5"/>"##,
                x - 4.0,
                y - 4.0
            );
        }
        Style::Rings => {
            let _ = write!(
                s,
                r##"<circle cx="{x:.1}" cy="{y:.1}" r="6" fill="none" stroke="{color}" stroke-width="1.5"/>"##
            );
        }
        _ => {
            let _ = write!(
                s,
                r##"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{color}"/>"##
            );
        }
    }
}

fn draw_series(s: &mut String, ser: &Series, color: &str, m: &Map) {
    let stride = ser.x.len().div_ceil(MAX_POINTS).max(1);
    let last = ser.x.len().min(ser.y.len()).saturating_sub(1);
    let pts: Vec<(f64, f64)> = ser
        .x
        .iter()
        .zip(&ser.y)
        .enumerate()
        .filter(|(i, _)| ser.style == Style::Band || i % stride == 0 || *i == last)
        .map(|(_, (&x, &y))| (m.px(x), m.py(y)))
        .collect();
    let finite = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite();
    match ser.style {
        Style::Points | Style::Crosses | Style::Squares | Style::Rings => {
            for p in pts.iter().filter(|p| finite(p) && m.inside(**p)) {
                marker(s, ser.style, *p, color);
            }
        }
        Style::Stems => {
            let base = if m.log { m.top + m.ph } else { m.py(0.0) };
            for p in pts.iter().filter(|p| finite(p)) {
                let d = clipped_path(&[(p.0, base), *p], m.window(2.0));
                if !d.is_empty() {
                    let _ = write!(s, r##"<path d="{d}" stroke="{color}" stroke-width="2"/>"##);
                }
                if m.inside(*p) {
                    marker(s, Style::Points, *p, color);
                }
            }
        }
        Style::Bars => {
            let w = bar_width(&ser.x);
            let base = if m.log { m.top + m.ph } else { m.py(0.0) };
            for (&x, &y) in ser.x.iter().zip(&ser.y) {
                let (xa, xb, yt) = (m.px(x - w / 2.0), m.px(x + w / 2.0), m.py(y));
                if !(xa.is_finite() && xb.is_finite() && yt.is_finite()) {
                    continue;
                }
                let _ = write!(
                    s,
                    r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{color}" fill-opacity="0.55" stroke="{color}"/>"##,
                    xa.min(xb),
                    yt.min(base),
                    (xb - xa).abs().max(0.5),
                    (base - yt).abs()
                );
            }
        }
        Style::Band => {
            let mut d = String::new();
            for p in pts.iter().filter(|p| finite(p)) {
                let (x, y) = clamp_to(*p, m.window(50.0));
                let _ = write!(d, "{}{x:.1},{y:.1}", if d.is_empty() { "M" } else { " L" });
            }
            if !d.is_empty() {
                let _ = write!(
                    s,
                    r##"<path d="{d} Z" fill="{color}" fill-opacity="0.2" stroke="none"/>"##
                );
            }
        }
        Style::HLine => {
            for y in ser.y.iter().map(|&y| m.py(y)).filter(|y| y.is_finite()) {
                let _ = write!(
                    s,
                    r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{color}" stroke-width="1.5"{}/>"##,
                    m.left,
                    m.left + m.pw,
                    ser.style.dash()
                );
            }
        }
        Style::VLine => {
            for x in ser.x.iter().map(|&x| m.px(x)).filter(|x| x.is_finite()) {
                let _ = write!(
                    s,
                    r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="{color}" stroke-width="1.5"{}/>"##,
                    m.top,
                    m.top + m.ph,
                    ser.style.dash()
                );
            }
        }
        Style::Line | Style::Dashed | Style::Dotted => {
            let d = clipped_path(&pts, m.window(2.0));
            if pts.len() == 1 && finite(&pts[0]) && m.inside(pts[0]) {
                marker(s, Style::Points, pts[0], color);
            } else if !d.is_empty() {
                let _ = write!(
                    s,
                    r##"<path d="{d}" fill="none" stroke="{color}" stroke-width="1.5"{}/>"##,
                    ser.style.dash()
                );
            }
        }
    }
}

fn clamp_to(p: (f64, f64), w: [f64; 4]) -> (f64, f64) {
    (p.0.clamp(w[0], w[2]), p.1.clamp(w[1], w[3]))
}

/// The legend: one entry per named series (its sample drawn in the series' style) and per
/// labelled circle.
fn legend(s: &mut String, c: &Chart, m: &Map) {
    if c.legend == LegendAt::Off {
        return;
    }
    let entries: Vec<(usize, &Series)> = c
        .series
        .iter()
        .enumerate()
        .filter(|(_, ser)| !ser.name.is_empty())
        .collect();
    let circles: Vec<&Circle> = c.circles.iter().filter(|ci| !ci.label.is_empty()).collect();
    let n = entries.len() + circles.len();
    if n == 0 {
        return;
    }
    let longest = entries
        .iter()
        .map(|(_, ser)| ser.name.chars().count())
        .chain(circles.iter().map(|ci| ci.label.chars().count()))
        .max()
        .unwrap_or(0);
    let (bw, bh) = (34.0 + 6.6 * longest as f64, 8.0 + 16.0 * n as f64);
    let (bx, by) = match c.legend {
        LegendAt::TopLeft => (m.left + 6.0, m.top + 6.0),
        LegendAt::BottomRight => (m.left + m.pw - bw - 6.0, m.top + m.ph - bh - 6.0),
        LegendAt::BottomLeft => (m.left + 6.0, m.top + m.ph - bh - 6.0),
        _ => (m.left + m.pw - bw - 6.0, m.top + 6.0),
    };
    let _ = write!(
        s,
        r##"<g class="legend"><rect x="{bx:.1}" y="{by:.1}" width="{bw:.1}" height="{bh:.1}" fill="white" fill-opacity="0.85" stroke="#bbb"/>"##
    );
    let mut row = 0.0;
    for (k, ser) in entries {
        let color = color_of(ser, k);
        let (lx, ly) = (bx + 6.0, by + 14.0 + 16.0 * row);
        let mid = (lx + 10.0, ly - 4.0);
        match ser.style {
            Style::Points | Style::Crosses | Style::Squares | Style::Rings => {
                marker(s, ser.style, mid, color)
            }
            Style::Stems => {
                let _ = write!(
                    s,
                    r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="2"/>"##,
                    mid.0,
                    ly + 1.0,
                    mid.0,
                    ly - 8.0
                );
                marker(s, Style::Points, (mid.0, ly - 8.0), color);
            }
            Style::Bars | Style::Band => {
                let op = if ser.style == Style::Bars { 0.55 } else { 0.2 };
                let _ = write!(
                    s,
                    r##"<rect x="{lx:.1}" y="{:.1}" width="20" height="9" fill="{color}" fill-opacity="{op}" stroke="{color}"/>"##,
                    ly - 9.0
                );
            }
            Style::Line | Style::Dashed | Style::Dotted | Style::HLine | Style::VLine => {
                let _ = write!(
                    s,
                    r##"<line x1="{lx:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="2"{}/>"##,
                    mid.1,
                    lx + 20.0,
                    mid.1,
                    ser.style.dash()
                );
            }
        }
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{ly:.1}">{}</text>"##,
            lx + 26.0,
            esc(&ser.name)
        );
        row += 1.0;
    }
    for ci in circles {
        let (lx, ly) = (bx + 6.0, by + 14.0 + 16.0 * row);
        let _ = write!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="5" fill="none" stroke="#888" stroke-dasharray="4 3"/><text x="{:.1}" y="{ly:.1}">{}</text>"##,
            lx + 10.0,
            ly - 4.0,
            lx + 26.0,
            esc(&ci.label)
        );
        row += 1.0;
    }
    s.push_str("</g>");
}

fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 || !span.is_finite() {
        return vec![lo];
    }
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 7.0)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-12 * span && out.len() < 20 {
        out.push(if t.abs() < 1e-12 * span { 0.0 } else { t });
        t += step;
    }
    out
}

/// Ticks of a log axis (in log10 units): the decades inside, with 2 and 5 added when fewer
/// than three decades show, every few decades when many do.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return vec![];
    }
    let (a, b) = (lo.ceil() as i32, hi.floor() as i32);
    let decades = (b - a + 1).max(0);
    let every = (decades / 8 + 1).max(1);
    let mut out: Vec<f64> = (a..=b).filter(|d| d % every == 0).map(f64::from).collect();
    if decades < 3 {
        for d in (lo.floor() as i32)..=(hi.ceil() as i32) {
            for m in [2.0f64, 5.0] {
                let v = f64::from(d) + m.log10();
                if v >= lo && v <= hi {
                    out.push(v);
                }
            }
        }
        out.sort_by(f64::total_cmp);
    }
    out
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-3 {
        let s = format!("{v:.1e}");
        s.replace(".0e", "e")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(series: Vec<Series>) -> Chart {
        Chart {
            title: "a < b & c".into(),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            series,
            ..Default::default()
        }
    }

    /// Every coordinate pair of every path's data.
    fn path_points(svg: &str) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for part in svg.split("<path d=\"").skip(1) {
            let d = &part[..part.find('"').unwrap()];
            for tok in d.split_whitespace() {
                let tok = tok.trim_start_matches(['M', 'L']).trim_end_matches('Z');
                if let Some((x, y)) = tok.split_once(',') {
                    out.push((x.parse().unwrap(), y.parse().unwrap()));
                }
            }
        }
        out
    }

    #[test]
    fn renders_well_formed_svg_with_every_series_and_escaped_text() {
        let mut c = chart(vec![
            Series::new("ref", vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 0.5], Style::Line),
            Series::new("pts", vec![0.5], vec![f64::NAN], Style::Points),
        ]);
        c.circles = vec![Circle {
            center: [1.0, 0.0],
            radius: 0.5,
            label: "Ms circle".into(),
        }];
        c.equal_aspect = true;
        let svg = render(&[c.clone(), c], 600.0, 300.0);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("a &lt; b &amp; c"));
        assert_eq!(svg.matches("<path").count(), 2);
        assert_eq!(svg.matches("class=\"xlabel\">x (m)<").count(), 2);
        assert_eq!(svg.matches("class=\"ylabel\">y (m)<").count(), 2);
        assert_eq!(svg.matches(">Ms circle</text>").count(), 2);
    }

    #[test]
    fn a_line_leaving_the_viewport_is_clipped_not_joined_by_a_chord() {
        // Out through the top at x = 1 and back at x = 3: two subpaths, nothing above the box.
        let x = vec![0.0, 1.0, 2.0, 3.0, 4.0];
        let y = vec![0.0, 0.5, 100.0, 0.5, 0.0];
        let mut c = chart(vec![Series::new("s", x, y, Style::Line)]);
        c.y_range = Some((-1.0, 1.0));
        let svg = render(&[c], 400.0, 300.0);
        let d = svg.split("<path d=\"").nth(1).unwrap();
        let d = &d[..d.find('"').unwrap()];
        assert_eq!(d.matches('M').count(), 2, "{d}");
        let (top, bottom) = (MARGIN.2 - 2.0, 300.0 - MARGIN.3 + 2.0);
        for (_, y) in path_points(&svg) {
            assert!(
                y >= top - 0.05 && y <= bottom + 0.05,
                "{y} outside {top}..{bottom}"
            );
        }
    }

    #[test]
    fn a_non_finite_sample_breaks_the_line() {
        let s = Series::new(
            "s",
            vec![0.0, 1.0, 2.0, 3.0],
            vec![0.0, 1.0, f64::NAN, 1.0],
            Style::Line,
        );
        let svg = render(&[chart(vec![s])], 400.0, 300.0);
        let d = svg.split("<path d=\"").nth(1).unwrap();
        assert_eq!(d[..d.find('"').unwrap()].matches('M').count(), 1);
        // The last point (3, 1) is isolated: no segment reaches it from (1, 1).
        assert_eq!(path_points(&svg).len(), 2);
    }

    #[test]
    fn clip_segment_keeps_the_inside_part() {
        let w = [0.0, 0.0, 10.0, 10.0];
        assert_eq!(
            clip_segment((-5.0, 5.0), (5.0, 5.0), w),
            Some(((0.0, 5.0), (5.0, 5.0)))
        );
        assert_eq!(clip_segment((-5.0, -5.0), (-1.0, 20.0), w), None);
        assert_eq!(
            clip_segment((2.0, 2.0), (3.0, 3.0), w),
            Some(((2.0, 2.0), (3.0, 3.0)))
        );
    }

    #[test]
    fn legend_samples_match_the_series_styles() {
        let c = chart(vec![
            Series::new("solid", vec![0.0, 1.0], vec![0.0, 1.0], Style::Line),
            Series::new("dashed", vec![0.0, 1.0], vec![1.0, 0.0], Style::Dashed),
            Series::new("poles", vec![0.5], vec![0.5], Style::Crosses),
            Series::hlines("limit", vec![0.8]),
            Series::new("", vec![0.0, 1.0], vec![0.5, 0.5], Style::Line),
        ]);
        let svg = render(&[c], 400.0, 300.0);
        let legend = svg.split("<g class=\"legend\">").nth(1).unwrap();
        for name in ["solid", "dashed", "poles", "limit"] {
            assert!(legend.contains(&format!(">{name}</text>")), "{name}");
        }
        assert_eq!(legend.matches("</text>").count(), 4);
        assert_eq!(legend.matches(Style::Dashed.dash()).count(), 1);
        assert_eq!(legend.matches(Style::HLine.dash()).count(), 1);
        // The cross sample is two strokes in the third colour, as on the plot.
        assert!(legend.contains(&format!("stroke=\"{}\" stroke-width=\"2\"/>", PALETTE[2])));
    }

    #[test]
    fn bars_reference_lines_and_stems_are_drawn() {
        let c = chart(vec![
            Series::new(
                "hist",
                vec![1.0, 2.0, 3.0],
                vec![4.0, 0.0, 2.0],
                Style::Bars,
            ),
            Series::vlines("t", vec![1.5, 2.5]),
            Series::new("imp", vec![0.0, 1.0], vec![0.5, 0.5], Style::Stems),
        ]);
        let svg = render(&[c], 400.0, 300.0);
        // Three bars, plus the frame, the background and the legend box and its two swatches.
        assert_eq!(svg.matches("fill-opacity=\"0.55\"").count(), 4);
        assert_eq!(svg.matches(Style::VLine.dash()).count(), 3);
        assert_eq!(svg.matches("<circle").count(), 3);
    }

    #[test]
    fn log_axis_ticks_are_decades_and_non_positive_values_break_the_line() {
        let t = log_ticks(-3.2, 1.1);
        assert_eq!(t, [-3.0, -2.0, -1.0, 0.0, 1.0]);
        let few = log_ticks(-0.5, 0.9);
        assert!(few.contains(&0.0) && few.iter().any(|v| (v - 2f64.log10()).abs() < 1e-12));
        let mut c = chart(vec![Series::new(
            "e",
            vec![0.0, 1.0, 2.0, 3.0],
            vec![1e-3, 1e-1, 0.0, 1.0],
            Style::Line,
        )]);
        c.y_log = true;
        let svg = render(&[c], 400.0, 300.0);
        assert!(svg.contains(">1e-3</text>") || svg.contains(">0.001</text>"));
        assert_eq!(path_points(&svg).len(), 2);
    }

    #[test]
    fn a_band_is_one_closed_polygon() {
        let s = Series::band(
            "p5-p95",
            &[0.0, 1.0, 2.0],
            &[0.0, 0.1, 0.2],
            &[1.0, 1.1, 1.2],
        );
        assert_eq!(s.x, [0.0, 1.0, 2.0, 2.0, 1.0, 0.0]);
        assert_eq!(s.y, [1.0, 1.1, 1.2, 0.2, 0.1, 0.0]);
        let svg = render(&[chart(vec![s])], 400.0, 300.0);
        assert_eq!(svg.matches(" Z\"").count(), 1);
    }

    #[test]
    fn panels_fill_a_grid_and_an_empty_plot_says_so() {
        let c = chart(vec![Series::new(
            "a",
            vec![0.0, 1.0],
            vec![0.0, 1.0],
            Style::Line,
        )]);
        let svg = render_grid(&[c.clone(), c.clone(), c], 2, 300.0, 200.0);
        assert!(svg.contains("width=\"600\" height=\"400\""));
        assert!(render(&[], 300.0, 200.0).contains("No data"));
    }

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks(-0.23, 0.91);
        assert!(t.len() >= 3 && t.iter().all(|v| *v >= -0.23 && *v <= 0.91));
        assert!(t.contains(&0.0));
    }
}
