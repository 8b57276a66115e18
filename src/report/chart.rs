//! x–y charts through plotters' SVG backend: linear or log axes, solid / dashed / point / bar
//! series, a legend, labelled reference lines and shaded bands.
//!
//! Text is emitted as SVG `<text>` elements (plotters' font-less layout estimate is used for
//! placement), so no font library is needed and the browser renders the glyphs.

use super::{Chart, ReportError, Scale, Series, Style};
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The series colours, in order (the "Tableau 10" palette), reused cyclically.
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The font family of every label (resolved by the SVG viewer).
pub(crate) const FONT: &str = "sans-serif";

/// The smallest drawable chart, pixels.
pub(crate) const MIN_SIZE: u32 = 120;

pub(crate) fn render_err(name: &str, msg: impl Into<String>) -> ReportError {
    ReportError::Render {
        name: name.to_string(),
        msg: msg.into(),
    }
}

/// A log-axis tick label: only at 1, 2 and 5 × 10^k (other key points, and near-duplicates
/// such as 9.99999 next to 10, stay unlabelled).
fn log_tick(v: f64) -> String {
    if !(v > 0.0 && v.is_finite()) {
        return String::new();
    }
    let mantissa = v / 10f64.powf(v.log10().floor());
    if [1.0, 2.0, 5.0]
        .iter()
        .any(|m| (mantissa - m).abs() < 1e-6 * m)
    {
        tick(v)
    } else {
        String::new()
    }
}

/// Formats a tick value compactly: no float noise, exponent notation for very large or small
/// magnitudes.
pub(crate) fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        // 1.00e3 -> 1e3, 2.50e-4 -> 2.5e-4
        match s.split_once('e') {
            Some((m, e)) => {
                let m = m.trim_end_matches('0').trim_end_matches('.');
                format!("{m}e{e}")
            }
            None => s,
        }
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}

/// [`tick`] for an axis spanning `span`: values within 1e-9 of the span from zero (float
/// noise such as `-5.55e-17`) are shown as `0`.
pub(crate) fn tick_snap(v: f64, span: f64) -> String {
    if v.abs() <= 1e-9 * span.abs() {
        "0".into()
    } else {
        tick(v)
    }
}

/// Checks that a chart's data can be drawn; returns the data ranges it implies.
/// An interval `(low, high)` on one axis.
type Interval = (f64, f64);

fn data_ranges(chart: &Chart) -> Result<(Interval, Interval), ReportError> {
    let name = chart.title.as_str();
    if chart.series.is_empty() {
        return Err(render_err(name, "no data series"));
    }
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut any = false;
    for s in &chart.series {
        if s.x.len() != s.y.len() {
            return Err(render_err(
                name,
                format!(
                    "series '{}': {} x values but {} y values",
                    s.label,
                    s.x.len(),
                    s.y.len()
                ),
            ));
        }
        for (i, (&x, &y)) in s.x.iter().zip(&s.y).enumerate() {
            if !x.is_finite() || !y.is_finite() {
                return Err(render_err(
                    name,
                    format!(
                        "series '{}': point {} ({x}, {y}) is not finite",
                        s.label,
                        i + 1
                    ),
                ));
            }
            if (chart.x_scale == Scale::Log && x <= 0.0)
                || (chart.y_scale == Scale::Log && y <= 0.0)
            {
                continue;
            }
            any = true;
            xr = (xr.0.min(x), xr.1.max(x));
            yr = (yr.0.min(y), yr.1.max(y));
        }
        if s.style == Style::Bars && chart.y_scale == Scale::Linear {
            yr = (yr.0.min(0.0), yr.1.max(0.0));
        }
    }
    if !any {
        return Err(render_err(
            name,
            "no drawable points (empty series, or nothing positive on a log axis)",
        ));
    }
    for &(lo, hi) in &chart.bands {
        if !lo.is_finite() || !hi.is_finite() {
            return Err(render_err(name, "band limits are not finite"));
        }
    }
    for (v, _) in chart.vlines.iter().chain(&chart.hlines) {
        if !v.is_finite() {
            return Err(render_err(name, "reference line position is not finite"));
        }
    }
    Ok((xr, yr))
}

/// Final axis range from the data range, scale, explicit range and padding fraction.
fn axis_range(
    name: &str,
    data: (f64, f64),
    scale: Scale,
    explicit: Option<(f64, f64)>,
    pad: f64,
) -> Result<(f64, f64), ReportError> {
    if let Some((lo, hi)) = explicit {
        let ok = lo.is_finite()
            && hi.is_finite()
            && lo < hi
            && (scale == Scale::Linear || (lo > 0.0 && (hi / lo).is_finite()));
        if !ok {
            return Err(render_err(name, format!("invalid axis range [{lo}, {hi}]")));
        }
        return Ok((lo, hi));
    }
    let (lo, hi) = data;
    let range = match scale {
        Scale::Linear => {
            if hi > lo {
                let p = (hi - lo) * pad;
                Ok((lo - p, hi + p))
            } else {
                let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
                Ok((lo - d, hi + d))
            }
        }
        Scale::Log => {
            let (a, b) = (lo.log10(), hi.log10());
            if b > a {
                // The padding stops at the ends of f64 (data up to 1.8e308 can be drawn).
                let p = (b - a) * pad;
                let (lo_p, hi_p) = (10f64.powf(a - p), 10f64.powf(b + p));
                let lo_p = if lo_p > 0.0 { lo_p } else { lo };
                let hi_p = if hi_p.is_finite() { hi_p } else { f64::MAX };
                Ok((lo_p, hi_p))
            } else {
                Ok((lo / 10f64.sqrt(), hi * 10f64.sqrt()))
            }
        }
    }?;
    // A log axis spans at most 300 decades: plotters' tick search loops without end when
    // the ratio of its ends overflows (a record with a value near 1e300 hung a run); data
    // below the cut is clipped.
    let range = match scale {
        Scale::Log if !(range.1 / range.0).is_finite() => (range.1 * 1e-300, range.1),
        _ => range,
    };
    if range.0.is_finite() && range.1.is_finite() && range.0 < range.1 {
        Ok(range)
    } else {
        Err(render_err(
            name,
            format!("data range [{lo}, {hi}] is too wide to draw"),
        ))
    }
}

/// Draws one chart on a drawing area.
pub(crate) fn draw_chart(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    chart: &Chart,
) -> Result<(), ReportError> {
    // A log y axis with nothing positive on it (the PSD of a constant record is zero) is
    // drawn linear instead, rather than failing a run whose numbers are fine.
    let linear;
    let chart = if chart.y_scale == Scale::Log
        && chart.series.iter().any(|s| !s.y.is_empty())
        && chart.series.iter().flat_map(|s| &s.y).all(|&y| y <= 0.0)
    {
        linear = Chart {
            y_scale: Scale::Linear,
            y_range: None,
            ..chart.clone()
        };
        &linear
    } else {
        chart
    };
    let (xd, yd) = data_ranges(chart)?;
    let name = chart.title.as_str();
    let x = axis_range(name, xd, chart.x_scale, chart.x_range, 0.0)?;
    let y = axis_range(name, yd, chart.y_scale, chart.y_range, 0.05)?;
    match (chart.x_scale, chart.y_scale) {
        (Scale::Linear, Scale::Linear) => draw_on(area, chart, x.0..x.1, y.0..y.1, x, y),
        (Scale::Log, Scale::Linear) => draw_on(area, chart, (x.0..x.1).log_scale(), y.0..y.1, x, y),
        (Scale::Linear, Scale::Log) => draw_on(area, chart, x.0..x.1, (y.0..y.1).log_scale(), x, y),
        (Scale::Log, Scale::Log) => draw_on(
            area,
            chart,
            (x.0..x.1).log_scale(),
            (y.0..y.1).log_scale(),
            x,
            y,
        ),
    }
}

fn points(s: &Series, chart: &Chart, x: (f64, f64), y: (f64, f64)) -> Vec<(f64, f64)> {
    s.x.iter()
        .zip(&s.y)
        .filter(|(&px, &py)| {
            !((chart.x_scale == Scale::Log && px <= 0.0)
                || (chart.y_scale == Scale::Log && py <= 0.0))
                && px >= x.0
                && px <= x.1
        })
        .map(|(&px, &py)| (px, py.clamp(y.0, y.1)))
        .collect()
}

/// Reduces a long line to at most about `2 * buckets` points, keeping each bucket's minimum
/// and maximum in their original order, so the drawn envelope is unchanged at screen
/// resolution. Lines whose x is not sorted are left alone.
pub(crate) fn decimate(pts: Vec<(f64, f64)>, buckets: usize) -> Vec<(f64, f64)> {
    let buckets = buckets.max(1);
    if pts.len() <= 2 * buckets || pts.windows(2).any(|w| w[1].0 < w[0].0) {
        return pts;
    }
    let size = pts.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in pts.chunks(size) {
        let mut lo = 0;
        let mut hi = 0;
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = (lo.min(hi), lo.max(hi));
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    if let (Some(first), Some(last)) = (pts.first(), pts.last()) {
        if out.first() != Some(first) {
            out.insert(0, *first);
        }
        if out.last() != Some(last) {
            out.push(*last);
        }
    }
    out
}

/// Bar width for a bar series: 90 % of the smallest spacing of its x values.
fn bar_width(xs: &[f64], x: (f64, f64)) -> f64 {
    let mut v: Vec<f64> = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let min_gap = v
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if min_gap.is_finite() {
        0.9 * min_gap
    } else {
        (x.1 - x.0) * 0.05
    }
}

fn draw_on<X, Y>(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    chart: &Chart,
    xs: X,
    ys: Y,
    x: (f64, f64),
    y: (f64, f64),
) -> Result<(), ReportError>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let name = chart.title.as_str();
    let e = |err: DrawingAreaErrorKind<_>| render_err(name, super::one_line(&err.to_string()));
    let mut ctx = ChartBuilder::on(area)
        .caption(&chart.title, (FONT, 21))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(68)
        .build_cartesian_2d(xs, ys)
        .map_err(e)?;
    let (xspan, yspan) = (x.1 - x.0, y.1 - y.0);
    let (xlin, ylin) = (
        chart.x_scale == Scale::Linear,
        chart.y_scale == Scale::Linear,
    );
    // plotters may emit the same log key point twice (once per decade): label it once.
    let (last_x, last_y) = (
        std::cell::RefCell::new(String::new()),
        std::cell::RefCell::new(String::new()),
    );
    let once = |last: &std::cell::RefCell<String>, label: String| {
        if label.is_empty() || *last.borrow() == label {
            String::new()
        } else {
            last.replace(label.clone());
            label
        }
    };
    let fmt_x = |v: &f64| {
        if xlin {
            tick_snap(*v, xspan)
        } else {
            once(&last_x, log_tick(*v))
        }
    };
    let fmt_y = |v: &f64| {
        if ylin {
            tick_snap(*v, yspan)
        } else {
            once(&last_y, log_tick(*v))
        }
    };
    ctx.configure_mesh()
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .x_label_formatter(&fmt_x)
        .y_label_formatter(&fmt_y)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        // Log axes already carry a line per 1..9 × 10^k; light lines between them would
        // crowd into a grey band.
        .x_max_light_lines(if xlin { 4 } else { 0 })
        .y_max_light_lines(if ylin { 4 } else { 0 })
        .draw()
        .map_err(e)?;

    // Shaded bands first, so data draws over them.
    for &(lo, hi) in &chart.bands {
        let (lo, hi) = (lo.min(hi).max(x.0), hi.max(lo).min(x.1));
        if lo < hi {
            ctx.draw_series(std::iter::once(Rectangle::new(
                [(lo, y.0), (hi, y.1)],
                RGBColor(44, 160, 44).mix(0.13).filled(),
            )))
            .map_err(e)?;
        }
    }

    let mut legend = false;
    let buckets = usize::try_from(ctx.plotting_area().dim_in_pixel().0).unwrap_or(1000);
    for (k, s) in chart.series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let mut pts = points(s, chart, x, y);
        if matches!(s.style, Style::Line | Style::Dashed) {
            pts = decimate(pts, buckets);
        }
        let anno = match s.style {
            Style::Line => ctx
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(e)?,
            Style::Dashed => ctx
                .draw_series(DashedLineSeries::new(pts, 7, 5, color.stroke_width(2)))
                .map_err(e)?,
            Style::Points => ctx
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                .map_err(e)?,
            Style::Bars => {
                let w = bar_width(&s.x, x) / 2.0;
                let base = if chart.y_scale == Scale::Log {
                    y.0
                } else {
                    0.0f64.clamp(y.0, y.1)
                };
                ctx.draw_series(pts.into_iter().map(|(px, py)| {
                    Rectangle::new(
                        [((px - w).max(x.0), base), ((px + w).min(x.1), py)],
                        color.mix(0.55).filled(),
                    )
                }))
                .map_err(e)?
            }
        };
        if !s.label.is_empty() {
            legend = true;
            let style = s.style;
            anno.label(s.label.as_str()).legend(move |(lx, ly)| {
                let el: DynElement<'static, SVGBackend<'_>, (i32, i32)> = match style {
                    Style::Bars | Style::Points => {
                        Rectangle::new([(lx, ly - 4), (lx + 16, ly + 4)], color.mix(0.7).filled())
                            .into_dyn()
                    }
                    Style::Dashed => DashedPathElement::new(
                        vec![(lx, ly), (lx + 18, ly)],
                        5,
                        3,
                        color.stroke_width(2),
                    )
                    .into_dyn(),
                    Style::Line => {
                        PathElement::new(vec![(lx, ly), (lx + 18, ly)], color.stroke_width(2))
                            .into_dyn()
                    }
                };
                el
            });
        }
    }

    let ref_color = RGBColor(90, 90, 90);
    let label_style = TextStyle::from((FONT, 15).into_font()).color(&ref_color);
    // Successive labels step down one line each, so nearby reference lines stay readable.
    for (i, (vx, label)) in chart.vlines.iter().enumerate() {
        if *vx < x.0 || *vx > x.1 {
            continue;
        }
        ctx.draw_series(DashedLineSeries::new(
            vec![(*vx, y.0), (*vx, y.1)],
            4,
            4,
            ref_color.stroke_width(1),
        ))
        .map_err(e)?;
        if !label.is_empty() {
            let style = label_style.pos(Pos::new(HPos::Left, VPos::Top));
            ctx.draw_series(std::iter::once(
                EmptyElement::at((*vx, y.1))
                    + Text::new(label.clone(), (4, 4 + 16 * (i as i32 % 4)), style),
            ))
            .map_err(e)?;
        }
    }
    for (hy, label) in &chart.hlines {
        if *hy < y.0 || *hy > y.1 {
            continue;
        }
        ctx.draw_series(DashedLineSeries::new(
            vec![(x.0, *hy), (x.1, *hy)],
            4,
            4,
            ref_color.stroke_width(1),
        ))
        .map_err(e)?;
        if !label.is_empty() {
            let style = label_style.pos(Pos::new(HPos::Right, VPos::Bottom));
            ctx.draw_series(std::iter::once(
                EmptyElement::at((x.1, *hy)) + Text::new(label.clone(), (-4, -3), style),
            ))
            .map_err(e)?;
        }
    }

    if legend {
        ctx.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FONT, 15))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

/// Checks the requested size of a figure.
pub(crate) fn check_size(name: &str, width: u32, height: u32) -> Result<(), ReportError> {
    if width < MIN_SIZE || height < MIN_SIZE || width > 20_000 || height > 20_000 {
        return Err(render_err(
            name,
            format!("figure size {width}x{height} px is outside {MIN_SIZE}..20000 px"),
        ));
    }
    Ok(())
}

/// See [`super::chart_svg`].
pub(crate) fn chart_svg(chart: &Chart, width: u32, height: u32) -> Result<String, ReportError> {
    check_size(&chart.title, width, height)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|err| render_err(&chart.title, super::one_line(&err.to_string())))?;
        draw_chart(&root, chart)?;
        root.present()
            .map_err(|err| render_err(&chart.title, super::one_line(&err.to_string())))?;
    }
    Ok(svg)
}

/// See [`super::panels_svg`].
pub(crate) fn panels_svg(charts: &[Chart], width: u32, height: u32) -> Result<String, ReportError> {
    if charts.is_empty() {
        return Err(render_err("panels", "no charts"));
    }
    check_size("panels", width, height)?;
    let n = u32::try_from(charts.len()).map_err(|_| render_err("panels", "too many charts"))?;
    let total = height
        .checked_mul(n)
        .filter(|t| *t <= 200_000)
        .ok_or_else(|| render_err("panels", "figure too tall"))?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, total)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|err| render_err("panels", super::one_line(&err.to_string())))?;
        let areas = root.split_evenly((charts.len(), 1));
        for (area, chart) in areas.iter().zip(charts) {
            draw_chart(area, chart)?;
        }
        root.present()
            .map_err(|err| render_err("panels", super::one_line(&err.to_string())))?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_envelope_and_ends() {
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| (i as f64, ((i * 7919) % 1000) as f64))
            .collect();
        let d = decimate(pts.clone(), 100);
        assert!(d.len() <= 202, "{}", d.len());
        assert_eq!(d.first(), pts.first());
        assert_eq!(d.last(), pts.last());
        let max = d.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        let min = d.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        assert_eq!((min, max), (0.0, 999.0));
        // Short lines are untouched.
        assert_eq!(decimate(pts[..50].to_vec(), 100), pts[..50].to_vec());
    }

    #[test]
    fn log_ticks_label_only_1_2_5() {
        assert_eq!(log_tick(10.0), "10");
        assert_eq!(log_tick(9.999_999_9), "");
        assert_eq!(log_tick(0.002), "0.002");
        assert_eq!(log_tick(30.0), "");
        assert_eq!(log_tick(0.0), "");
    }

    /// A log axis over data spanning f64's whole range (a fit's cost from 1e-310 up to 1e300
    /// once a record held a value of 1e140) is drawn over its top 300 decades; before, the
    /// ratio of its ends overflowed and plotters' tick search never returned. Likewise an
    /// explicit log range whose ends' ratio overflows is refused.
    #[test]
    fn log_axis_over_the_whole_f64_range_renders() {
        use super::super::{Scale, Series};
        let chart = Chart::new("cost", "iteration", "cost")
            .scales(Scale::Linear, Scale::Log)
            .with(Series::line(
                "cost",
                &[1.0, 2.0, 3.0],
                &[1e300, 1.0, 1e-310],
            ));
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(chart_svg(&chart, 400, 300).map(|s| s.len()));
        });
        let done = rx.recv_timeout(std::time::Duration::from_secs(30));
        assert!(matches!(done, Ok(Ok(n)) if n > 0), "{done:?}");
        let (a, b) = axis_range("c", (1e-310, 1e300), Scale::Log, None, 0.05).unwrap();
        assert!(
            b >= 1e300 && (b / a).is_finite() && b / a <= 1.01e300,
            "{a:e} {b:e}"
        );
        assert!(axis_range("c", (1.0, 2.0), Scale::Log, Some((1e-300, 1e300)), 0.0).is_err());
    }

    #[test]
    fn tick_labels_are_compact() {
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(tick(1000.0), "1000");
        assert_eq!(tick(1e5), "1e5");
        assert_eq!(tick(2.5e-4), "2.5e-4");
        assert_eq!(tick(-0.0), "0");
        assert_eq!(tick(-1.5), "-1.5");
    }
}
