//! The line-and-band figure of a one-grid sweep: the metric's median and spread against the
//! grid value, with the success rate beneath.

use super::*;

/// The line-and-band figure of a one-grid sweep: the metric's median over the samples, its
/// p10–p90 band, failures marked.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    /// Title.
    pub title: String,
    /// The grid.
    pub x: GridAxis,
    /// Per point: `(p10, median, p90)`, if any flight gave a value.
    pub points: Vec<Option<(f64, f64, f64)>>,
    /// Per point: fraction of flights that succeeded (`None`: not flown).
    pub success: Vec<Option<f64>>,
    /// Y axis description.
    pub value_label: String,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The best point.
    pub best: Option<usize>,
}

impl Band {
    /// The band figure of a one-grid sweep.
    pub fn of_sweep(
        plan: &StudyPlan,
        stats: &[PointStats],
        metric: &str,
        log_y: bool,
        study: Option<&StudyScenario>,
    ) -> Result<Band, String> {
        require_grids(plan, 1, "a line plot needs one grid")?;
        let n = plan.points();
        let mut points = vec![None; n];
        let mut success = vec![None; n];
        for p in stats {
            if p.grid_point < n {
                points[p.grid_point] = p.metric.as_ref().map(|m| (m.p10, m.median, m.p90));
                success[p.grid_point] = Some(p.success_rate);
            }
        }
        let (name, value_label) = sweep_labels(study, metric);
        Ok(Band {
            title: format!(
                "{name}: {metric}, median and p10–p90 over {} flight(s) per point",
                plan.samples
            ),
            x: GridAxis::of(&plan.grids[0]),
            points,
            success,
            value_label,
            log_y,
            best: best_point(stats, metric).map(|p| p.grid_point),
        })
    }

    /// The x coordinate of point `i`: its value, or its index on lists.
    fn x_of(&self, i: usize) -> f64 {
        match &self.x.values {
            Some(v) => v[i],
            None => i as f64,
        }
    }

    /// The medians and their p10–p90 spread: error bars on lists, a band and a line on
    /// numeric grids.
    fn draw_medians<DB: DrawingBackend, XC, YC>(
        &self,
        chart: &mut ChartContext<'_, DB, Cartesian2d<XC, YC>>,
        size: &FigureSize,
        xs: &[f64],
        y_lo: f64,
        list: bool,
        line: ShapeStyle,
    ) -> Result<(), String>
    where
        XC: Ranged<ValueType = f64>,
        YC: Ranged<ValueType = f64>,
    {
        let n = self.points.len();
        let blue = RGBColor(31, 119, 180);
        let band = blue.mix(0.25).filled();
        let runs = runs(&self.points);
        if list {
            // Categories: no line between them; the p10–p90 range as an error bar, the
            // median as a dot.
            let w = size.px(10.0).max(3);
            let bars: Vec<(f64, (f64, f64, f64))> = (0..n)
                .filter_map(|i| self.points[i].map(|p| (xs[i], p)))
                .collect();
            if !bars.is_empty() {
                chart
                    .draw_series(
                        bars.iter().map(|&(x, (lo, _, hi))| {
                            PathElement::new(vec![(x, lo), (x, hi)], line)
                        }),
                    )
                    .map_err(err)?
                    .label("median, p10–p90")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y - 6), (x, y + 6)], line));
                let caps = bars.iter().flat_map(|&(x, (lo, _, hi))| [(x, lo), (x, hi)]);
                chart
                    .draw_series(caps.map(|p| {
                        EmptyElement::at(p) + PathElement::new(vec![(-w, 0), (w, 0)], line)
                    }))
                    .map_err(err)?;
                chart
                    .draw_series(bars.iter().map(|&(x, (_, m, _))| {
                        Circle::new((x, m), size.px(5.0).max(3), blue.filled())
                    }))
                    .map_err(err)?;
            }
        } else {
            // The band, one polygon per run of consecutive points with values.
            for run in &runs {
                let value = |i: usize| self.points[i].unwrap_or((y_lo, y_lo, y_lo));
                let mut poly: Vec<(f64, f64)> = run.iter().map(|&i| (xs[i], value(i).2)).collect();
                poly.extend(run.iter().rev().map(|&i| (xs[i], value(i).0)));
                let s = chart
                    .draw_series(std::iter::once(Polygon::new(poly, band)))
                    .map_err(err)?;
                if std::ptr::eq(run, &runs[0]) {
                    s.label("p10–p90")
                        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], band));
                }
            }
            for (k, run) in runs.iter().enumerate() {
                let s = chart
                    .draw_series(LineSeries::new(
                        run.iter()
                            .filter_map(|&i| self.points[i].map(|(_, m, _)| (xs[i], m))),
                        line,
                    ))
                    .map_err(err)?;
                if k == 0 {
                    s.label("median")
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], line));
                }
            }
        }
        Ok(())
    }

    /// Failed points (crosses at the bottom: none succeeded; rings: some failed) and the
    /// best point.
    fn draw_marks<DB: DrawingBackend, XC, YC>(
        &self,
        chart: &mut ChartContext<'_, DB, Cartesian2d<XC, YC>>,
        size: &FigureSize,
        xs: &[f64],
        y_lo: f64,
    ) -> Result<(), String>
    where
        XC: Ranged<ValueType = f64>,
        YC: Ranged<ValueType = f64>,
    {
        let n = self.points.len();
        // Failures: red crosses at the bottom (none succeeded), rings on the line (some).
        let r = size.px(6.0).max(3);
        let red = RGBColor(200, 30, 30).stroke_width(size.px(2.0).max(1) as u32);
        let failed: Vec<(f64, f64)> = (0..n)
            .filter(|&i| self.success[i].is_some_and(|s| s <= 0.0))
            .map(|i| (xs[i], y_lo))
            .collect();
        if !failed.is_empty() {
            chart
                .draw_series(failed.iter().map(|&p| Cross::new(p, r, red)))
                .map_err(err)?
                .label("no flight succeeded")
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, red));
        }
        let partial: Vec<(f64, f64)> = (0..n)
            .filter(|&i| self.success[i].is_some_and(|s| s > 0.0 && s < 1.0))
            .filter_map(|i| self.points[i].map(|(_, m, _)| (xs[i], m)))
            .collect();
        if !partial.is_empty() {
            chart
                .draw_series(partial.iter().map(|&p| Circle::new(p, r, red)))
                .map_err(err)?
                .label("some flights failed")
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, red));
        }
        if let Some(b) = self.best
            && let Some((_, m, _)) = self.points[b]
        {
            let star = BLACK.filled();
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (xs[b], m),
                    size.px(8.0).max(4),
                    star,
                )))
                .map_err(err)?
                .label(format!("best: {}", self.x.ticks[b]))
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, star));
        }
        Ok(())
    }

    fn draw_in<DB: DrawingBackend, X, Y>(
        &self,
        root: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        xr: impl Fn() -> X,
        yr: Y,
        y_lo: f64,
    ) -> Result<(), String>
    where
        X: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y: AsRangedCoord<Value = f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let n = self.points.len();
        let xs: Vec<f64> = (0..n).map(|i| self.x_of(i)).collect();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FONT, size.font(17.0)))
            .margin(size.px(12.0))
            .x_label_area_size(size.px(52.0))
            .y_label_area_size(size.px(72.0))
            .right_y_label_area_size(size.px(64.0))
            .build_cartesian_2d(xr(), yr)
            .map_err(err)?
            .set_secondary_coord(xr(), -0.03..1.03);
        let list = self.x.values.is_none();
        let stride = label_stride(n, 12);
        let xfmt = |v: &f64| {
            if list {
                index_label(*v, &self.x.ticks, stride)
            } else {
                tick(*v)
            }
        };
        let yfmt = |v: &f64| tick(*v);
        chart
            .configure_mesh()
            .x_labels(if list { n.min(40) } else { 10 })
            .y_labels(10)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_desc(&self.x.label)
            .y_desc(&self.value_label)
            .label_style((FONT, size.font(13.0)))
            .axis_desc_style((FONT, size.font(15.0)))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(err)?;
        let pct = |v: &f64| format!("{:.0} %", 100.0 * v);
        chart
            .configure_secondary_axes()
            .y_labels(6)
            .y_label_formatter(&pct)
            .y_desc("success rate (orange)")
            .label_style((FONT, size.font(13.0)))
            .axis_desc_style((FONT, size.font(15.0)))
            .draw()
            .map_err(err)?;
        let blue = RGBColor(31, 119, 180);
        let line = blue.stroke_width(size.px(2.0).max(1) as u32);
        self.draw_medians(&mut chart, size, &xs, y_lo, list, line)?;
        // The success rate on the right axis (orange squares, joined on numeric grids).
        let orange = RGBColor(230, 120, 10);
        let oline = orange.stroke_width(size.px(1.5).max(1) as u32);
        let rate: Vec<(f64, f64)> = (0..n)
            .filter_map(|i| self.success[i].map(|s| (xs[i], s)))
            .collect();
        if !rate.is_empty() {
            if !list {
                chart
                    .draw_secondary_series(LineSeries::new(rate.iter().copied(), oline))
                    .map_err(err)?;
            }
            let half = size.px(4.0).max(2);
            chart
                .draw_secondary_series(rate.iter().map(|&p| {
                    EmptyElement::at(p)
                        + Rectangle::new([(-half, -half), (half, half)], orange.filled())
                }))
                .map_err(err)?
                .label("success rate")
                .legend(move |(x, y)| {
                    Rectangle::new([(x + 6, y - 4), (x + 14, y + 4)], orange.filled())
                });
        }
        self.draw_marks(&mut chart, size, &xs, y_lo)?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font((FONT, size.font(12.5)))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

impl Figure for Band {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        size: &FigureSize,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let n = self.points.len();
        let xs: Vec<f64> = (0..n).map(|i| self.x_of(i)).collect();
        let x_log = self.x.log && xs.iter().all(|x| *x > 0.0);
        let (mut x_lo, mut x_hi) = (
            xs.iter().copied().fold(f64::INFINITY, f64::min),
            xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        if x_hi <= x_lo {
            (x_lo, x_hi) = if x_log {
                (x_lo / 2.0, x_hi * 2.0)
            } else {
                (x_lo - 0.5, x_hi + 0.5)
            };
        }
        let ys: Vec<f64> = self
            .points
            .iter()
            .flatten()
            .flat_map(|(a, b, c)| [*a, *b, *c])
            .filter(|v| v.is_finite() && (!self.log_y || *v > 0.0))
            .collect();
        let (mut y_lo, mut y_hi) = (
            ys.iter().copied().fold(f64::INFINITY, f64::min),
            ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        let y_log = self.log_y && y_lo.is_finite();
        if !y_lo.is_finite() {
            (y_lo, y_hi) = (0.0, 1.0);
        }
        if y_hi <= y_lo {
            (y_lo, y_hi) = if y_log {
                (y_lo / 2.0, y_hi * 2.0)
            } else {
                (y_lo - 0.5, y_hi + 0.5)
            };
        }
        // Margins: a few per cent of the span (in log space on log axes).
        let widen = |lo: f64, hi: f64, log: bool, f: f64| {
            if log {
                let r = (hi / lo).powf(f);
                (lo / r, hi * r)
            } else {
                let d = f * (hi - lo);
                (lo - d, hi + d)
            }
        };
        // Categories sit half a slot in from the ends; numbers get a small margin.
        let (x_lo, x_hi) = if self.x.values.is_none() {
            (-0.5, n as f64 - 0.5)
        } else {
            widen(x_lo, x_hi, x_log, 0.03)
        };
        let (y_lo, y_hi) = widen(y_lo, y_hi, y_log, 0.06);
        // Where failed points are drawn: just above the bottom.
        let y_fail = if y_log {
            y_lo * (y_hi / y_lo).powf(0.025)
        } else {
            y_lo + 0.025 * (y_hi - y_lo)
        };
        match (x_log, y_log) {
            (false, false) => self.draw_in(root, size, || x_lo..x_hi, y_lo..y_hi, y_fail),
            (true, false) => self.draw_in(root, size, || log_axis(x_lo, x_hi), y_lo..y_hi, y_fail),
            (false, true) => self.draw_in(root, size, || x_lo..x_hi, log_axis(y_lo, y_hi), y_fail),
            (true, true) => self.draw_in(
                root,
                size,
                || log_axis(x_lo, x_hi),
                log_axis(y_lo, y_hi),
                y_fail,
            ),
        }
    }
}

/// Runs of consecutive indices whose entries are `Some`.
fn runs<T>(v: &[Option<T>]) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut cur = Vec::new();
    for (i, p) in v.iter().enumerate() {
        if p.is_some() {
            cur.push(i);
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}
