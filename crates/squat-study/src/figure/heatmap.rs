//! The heatmap of a two-grid sweep: one cell per grid point, coloured by the metric, with
//! the best point and the scenario's own values marked.

use super::*;

/// One cell of a heatmap (one grid point).
#[derive(Clone, Debug, PartialEq)]
pub struct HeatCell {
    /// The statistic shown (mean of the metric), if any flight gave one.
    pub value: Option<f64>,
    /// Fraction of flights that succeeded.
    pub success_rate: f64,
    /// Some flight diverged.
    pub diverged: bool,
    /// Some flight collided.
    pub collided: bool,
    /// Flights flown here (0: not flown yet).
    pub flights: usize,
}

/// The heatmap of a two-grid sweep: x = first grid, y = second.
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    /// Title above the map.
    pub title: String,
    /// First grid.
    pub x: GridAxis,
    /// Second grid.
    pub y: GridAxis,
    /// Cells, `ix * ny + iy` (the sweep's grid-point order).
    pub cells: Vec<HeatCell>,
    /// Colour bar description (metric and unit).
    pub value_label: String,
    /// Logarithmic colour scale.
    pub log_color: bool,
    /// Larger values are better (the colour map is then reversed, so best is always yellow).
    pub higher_better: bool,
    /// The best cell `(ix, iy)`.
    pub best: Option<(usize, usize)>,
    /// The scenario's own values as fractional cell indices, when inside the grid.
    pub current: Option<(f64, f64)>,
}

/// Cells of a sweep from its per-point figures (points not flown yet stay empty).
pub fn heat_cells(points: usize, stats: &[PointStats]) -> Vec<HeatCell> {
    let mut cells = vec![
        HeatCell {
            value: None,
            success_rate: 0.0,
            diverged: false,
            collided: false,
            flights: 0,
        };
        points
    ];
    for p in stats {
        if let Some(c) = cells.get_mut(p.grid_point) {
            *c = HeatCell {
                value: p.metric.as_ref().map(|m| m.mean),
                success_rate: p.success_rate,
                diverged: p.diverged > 0,
                collided: p.collided > 0,
                flights: p.flights,
            };
        }
    }
    cells
}

impl Heatmap {
    /// The heatmap of a two-grid sweep.
    pub fn of_sweep(
        plan: &StudyPlan,
        stats: &[PointStats],
        metric: &str,
        log_color: bool,
        study: Option<&StudyScenario>,
    ) -> Result<Heatmap, String> {
        require_grids(plan, 2, "a heatmap needs two grids")?;
        let (gx, gy) = (&plan.grids[0], &plan.grids[1]);
        let (x, y) = (GridAxis::of(gx), GridAxis::of(gy));
        let ny = gy.values.len();
        let best = best_point(stats, metric).map(|p| (p.grid_point / ny, p.grid_point % ny));
        let current = study.and_then(|s| {
            let px = x.position(s.number_at(&gx.key)?)?;
            let py = y.position(s.number_at(&gy.key)?)?;
            Some((px, py))
        });
        let samples = plan.samples;
        let (name, value_label) = sweep_labels(study, metric);
        Ok(Heatmap {
            title: format!(
                "{name}: mean {metric}{}",
                if samples > 1 {
                    format!(" over {samples} flights per cell")
                } else {
                    String::new()
                }
            ),
            x,
            y,
            cells: heat_cells(plan.points(), stats),
            value_label,
            log_color,
            higher_better: higher_is_better(metric),
            best,
            current,
        })
    }

    /// Range of the colour scale: the values of cells where every flight succeeded (or of
    /// every cell with a value when none did); log scales ignore values ≤ 0.
    pub fn value_range(&self) -> Option<(f64, f64)> {
        let usable = |c: &&HeatCell| {
            c.value
                .is_some_and(|v| v.is_finite() && (!self.log_color || v > 0.0))
        };
        let mut vals: Vec<f64> = self
            .cells
            .iter()
            .filter(usable)
            .filter(|c| c.success_rate >= 1.0)
            .filter_map(|c| c.value)
            .collect();
        if vals.is_empty() {
            vals = self
                .cells
                .iter()
                .filter(usable)
                .filter_map(|c| c.value)
                .collect();
        }
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            return None;
        }
        if hi > lo {
            Some((lo, hi))
        } else {
            let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
            Some(if self.log_color {
                (lo / 1.5, lo * 1.5)
            } else {
                (lo - pad, lo + pad)
            })
        }
    }

    /// Where `v` falls on the colour scale, 0 (low end) to 1.
    fn scale_position(&self, v: f64, (lo, hi): (f64, f64)) -> f64 {
        if self.log_color {
            if v <= 0.0 {
                return 0.0;
            }
            (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
        } else {
            (v - lo) / (hi - lo)
        }
    }

    /// The RGB colour of a value: viridis with the best end yellow.
    pub fn color_of(&self, v: f64, range: (f64, f64)) -> [u8; 3] {
        let t = self.scale_position(v, range).clamp(0.0, 1.0);
        viridis(if self.higher_better { t } else { 1.0 - t })
    }

    fn nx(&self) -> usize {
        self.x.ticks.len()
    }

    fn ny(&self) -> usize {
        self.y.ticks.len()
    }
}

/// Fill colours of cells where no flight succeeded.
const DIVERGED_FILL: RGBColor = RGBColor(150, 150, 150);
const COLLIDED_FILL: RGBColor = RGBColor(190, 90, 80);

impl Figure for Heatmap {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        size: &FigureSize,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (w, h) = (size.width_px as i32, size.height_px as i32);
        let bar_w = size.px(120.0).min(w / 3);
        // The legend wraps onto as many rows as the width needs, and the title shrinks
        // (to 60 %, then is cut with an ellipsis) to fit over the map: at 4×3 in both
        // used to run off the figure's edges.
        let rows = self.legend_rows(root, size, w)?;
        let legend_h = size.px(10.0) + rows.len() as i32 * size.px(24.0);
        let (upper, legend) = root.split_vertically(h - legend_h);
        let (main, bar) = upper.split_horizontally(w - bar_w);
        let (nx, ny) = (self.nx(), self.ny());
        let label_font = (FONT, size.font(13.0)).into_font();
        let desc_font = (FONT, size.font(15.0)).into_font();
        let (title, title_pt) = fit_title(
            root,
            &self.title,
            size.font(18.0),
            w - bar_w - size.px(20.0),
        )?;
        let mut chart = ChartBuilder::on(&main)
            .caption(&title, (FONT, title_pt))
            .margin(size.px(10.0))
            .x_label_area_size(size.px(52.0))
            .y_label_area_size(size.px(64.0))
            .build_cartesian_2d(-0.5f64..nx as f64 - 0.5, -0.5f64..ny as f64 - 0.5)
            .map_err(err)?;
        let (sx, sy) = (label_stride(nx, 12), label_stride(ny, 12));
        let xfmt = |v: &f64| index_label(*v, &self.x.ticks, sx);
        let yfmt = |v: &f64| index_label(*v, &self.y.ticks, sy);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nx.min(40))
            .y_labels(ny.min(40))
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_desc(&self.x.label)
            .y_desc(&self.y.label)
            .label_style(label_font.clone())
            .axis_desc_style(desc_font.clone())
            .draw()
            .map_err(err)?;
        let range = self.value_range();
        let stroke = size.px(1.5).max(1) as u32;
        for ix in 0..nx {
            for iy in 0..ny {
                let Some(c) = self.cells.get(ix * ny + iy) else {
                    continue;
                };
                if c.flights == 0 {
                    continue;
                }
                let (x0, y0, x1, y1) = (
                    ix as f64 - 0.5,
                    iy as f64 - 0.5,
                    ix as f64 + 0.5,
                    iy as f64 + 0.5,
                );
                let fill = match (c.success_rate > 0.0, c.value, range) {
                    (true, Some(v), Some(r)) => {
                        let [r_, g, b] = self.color_of(v, r);
                        RGBColor(r_, g, b)
                    }
                    _ if c.collided => COLLIDED_FILL,
                    _ => DIVERGED_FILL,
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        fill.filled(),
                    )))
                    .map_err(err)?;
                if c.success_rate <= 0.0 {
                    // No flight succeeded: a cross over the cell.
                    let s = BLACK.stroke_width(stroke);
                    let (a, b) = (0.32, 0.32);
                    chart
                        .draw_series([
                            PathElement::new(
                                vec![
                                    (ix as f64 - a, iy as f64 - b),
                                    (ix as f64 + a, iy as f64 + b),
                                ],
                                s,
                            ),
                            PathElement::new(
                                vec![
                                    (ix as f64 - a, iy as f64 + b),
                                    (ix as f64 + a, iy as f64 - b),
                                ],
                                s,
                            ),
                        ])
                        .map_err(err)?;
                } else if c.success_rate < 1.0 {
                    // Some flights failed: a hollow dot.
                    chart
                        .draw_series(std::iter::once(Circle::new(
                            (ix as f64, iy as f64),
                            size.px(4.0).max(2),
                            BLACK.stroke_width(stroke),
                        )))
                        .map_err(err)?;
                }
            }
        }
        if let Some((bx, by)) = self.best {
            let (x0, y0, x1, y1) = (
                bx as f64 - 0.5,
                by as f64 - 0.5,
                bx as f64 + 0.5,
                by as f64 + 0.5,
            );
            for (col, wdt) in [(WHITE, 3.5), (BLACK, 1.5)] {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, y0), (x1, y1)],
                        col.stroke_width(size.px(wdt).max(1) as u32),
                    )))
                    .map_err(err)?;
            }
        }
        if let Some((cx, cy)) = self.current {
            // A ringed red dot, not a cross: crosses mean "no flight succeeded".
            let r = size.px(7.0).max(3);
            for (col, wdt) in [(WHITE, 5.0), (RED, 2.5)] {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (cx, cy),
                        r,
                        col.stroke_width(size.px(wdt).max(1) as u32),
                    )))
                    .map_err(err)?;
            }
            chart
                .draw_series(std::iter::once(Circle::new(
                    (cx, cy),
                    size.px(2.5).max(1),
                    RED.filled(),
                )))
                .map_err(err)?;
        }
        // A colour bar only when some cell is coloured: with no successful flight anywhere
        // a scale would explain nothing on the map.
        if self
            .cells
            .iter()
            .any(|c| c.success_rate > 0.0 && c.value.is_some())
        {
            self.draw_color_bar(&bar, size, range)?;
        } else {
            bar.draw(&Text::new(
                "no cell coloured:",
                (size.px(4.0), size.px(60.0)),
                (FONT, size.font(12.0)).into_font().color(&BLACK),
            ))
            .map_err(err)?;
            bar.draw(&Text::new(
                "no flight succeeded",
                (size.px(4.0), size.px(78.0)),
                (FONT, size.font(12.0)).into_font().color(&BLACK),
            ))
            .map_err(err)?;
        }
        self.draw_legend(&legend, size, &rows)
    }
}

impl Heatmap {
    fn draw_color_bar<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        range: Option<(f64, f64)>,
    ) -> Result<(), String> {
        let Some((lo, hi)) = range else {
            return Ok(());
        };
        if self.log_color {
            self.color_bar_in(area, size, (lo, hi), log_axis(lo, hi))
        } else {
            self.color_bar_in(area, size, (lo, hi), lo..hi)
        }
    }

    fn color_bar_in<DB: DrawingBackend, Y>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        (lo, hi): (f64, f64),
        y: Y,
    ) -> Result<(), String>
    where
        Y: AsRangedCoord<Value = f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(area)
            .margin_top(size.px(44.0))
            .margin_bottom(size.px(62.0))
            .margin_right(size.px(8.0))
            .y_label_area_size(size.px(48.0))
            .build_cartesian_2d(0f64..1f64, y)
            .map_err(err)?;
        let fmt = |v: &f64| tick(*v);
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(8)
            .y_label_formatter(&fmt)
            .y_desc(&self.value_label)
            .label_style((FONT, size.font(12.0)))
            .axis_desc_style((FONT, size.font(13.0)))
            .draw()
            .map_err(err)?;
        let steps = 128;
        let at = |i: usize| {
            let t = i as f64 / steps as f64;
            if self.log_color {
                (lo.ln() + t * (hi.ln() - lo.ln())).exp()
            } else {
                lo + t * (hi - lo)
            }
        };
        chart
            .draw_series((0..steps).map(|i| {
                let (a, b) = (at(i), at(i + 1));
                let mid = if self.log_color {
                    (a * b).sqrt()
                } else {
                    0.5 * (a + b)
                };
                let [r, g, bl] = self.color_of(mid, (lo, hi));
                Rectangle::new([(0.0, a), (1.0, b)], RGBColor(r, g, bl).filled())
            }))
            .map_err(err)?;
        Ok(())
    }

    /// The legend's entries, in order.
    fn legend_entries(&self) -> Vec<(LegendMark, &'static str)> {
        let mut v = vec![
            (LegendMark::Crossed(DIVERGED_FILL), "no flight succeeded"),
            (LegendMark::Crossed(COLLIDED_FILL), "collided"),
            (LegendMark::Ring, "some flights failed"),
            (LegendMark::Frame, "best"),
        ];
        if self.current.is_some() {
            v.push((LegendMark::Marker, "the scenario's values"));
        }
        v
    }

    /// The legend's entries laid out in rows that fit `width_px`: per row, each entry
    /// with its left edge.
    #[allow(clippy::type_complexity)]
    fn legend_rows<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        width_px: i32,
    ) -> Result<Vec<Vec<(i32, LegendMark, &'static str)>>, String> {
        let font = (FONT, size.font(12.5)).into_font();
        let (left, box_w, gap, after) = (size.px(14.0), size.px(14.0), size.px(6.0), size.px(20.0));
        let mut rows: Vec<Vec<(i32, LegendMark, &'static str)>> = vec![Vec::new()];
        let mut x = left;
        for (mark, label) in self.legend_entries() {
            let (tw, _) = area
                .estimate_text_size(label, &font.clone().into_text_style(area))
                .map_err(err)?;
            let item_w = box_w + gap + tw as i32;
            let row = rows.last_mut().expect("one row");
            if !row.is_empty() && x + item_w > width_px - left {
                rows.push(Vec::new());
                x = left;
            }
            rows.last_mut().expect("one row").push((x, mark, label));
            x += item_w + after;
        }
        Ok(rows)
    }

    fn draw_legend<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        size: &FigureSize,
        rows: &[Vec<(i32, LegendMark, &'static str)>],
    ) -> Result<(), String> {
        let font = (FONT, size.font(12.5)).into_font().color(&BLACK);
        let box_w = size.px(14.0);
        let stroke = size.px(1.5).max(1) as u32;
        let gap = size.px(6.0);
        for (r, row) in rows.iter().enumerate() {
            let y = size.px(10.0) + r as i32 * size.px(24.0);
            for &(x, mark, label) in row {
                match mark {
                    LegendMark::Crossed(fill) => {
                        area.draw(&Rectangle::new(
                            [(x, y), (x + box_w, y + box_w)],
                            fill.filled(),
                        ))
                        .map_err(err)?;
                        for (a, b) in [
                            ((2, 2), (box_w - 2, box_w - 2)),
                            ((2, box_w - 2), (box_w - 2, 2)),
                        ] {
                            area.draw(&PathElement::new(
                                vec![(x + a.0, y + a.1), (x + b.0, y + b.1)],
                                BLACK.stroke_width(stroke),
                            ))
                            .map_err(err)?;
                        }
                    }
                    LegendMark::Ring => area
                        .draw(&Circle::new(
                            (x + box_w / 2, y + box_w / 2),
                            (box_w / 3).max(2) as u32,
                            BLACK.stroke_width(stroke),
                        ))
                        .map_err(err)?,
                    LegendMark::Frame => {
                        for (c, wdt) in [(WHITE, 3.0), (BLACK, 1.5)] {
                            area.draw(&Rectangle::new(
                                [(x, y), (x + box_w, y + box_w)],
                                c.stroke_width(size.px(wdt).max(1) as u32),
                            ))
                            .map_err(err)?;
                        }
                    }
                    LegendMark::Marker => {
                        let c = (x + box_w / 2, y + box_w / 2);
                        area.draw(&Circle::new(
                            c,
                            (box_w / 2).max(2) as u32,
                            RED.stroke_width(size.px(2.0).max(1) as u32),
                        ))
                        .map_err(err)?;
                        area.draw(&Circle::new(c, size.px(2.5).max(1) as u32, RED.filled()))
                            .map_err(err)?;
                    }
                }
                area.draw(&Text::new(
                    label.to_string(),
                    (x + box_w + gap, y),
                    font.clone(),
                ))
                .map_err(err)?;
            }
        }
        Ok(())
    }
}

/// The mark beside a legend entry.
#[derive(Clone, Copy, Debug)]
enum LegendMark {
    /// A filled box crossed out (no flight succeeded).
    Crossed(RGBColor),
    /// A hollow dot (some flights failed).
    Ring,
    /// A framed box (the best cell).
    Frame,
    /// The ringed red dot of the scenario's own values.
    Marker,
}

/// `title` and the font size (pt at the figure's scale) at which it fits `width_px`:
/// `pt` if it fits, smaller down to 60 % of it, then cut with an ellipsis at that size.
fn fit_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    pt: f64,
    width_px: i32,
) -> Result<(String, f64), String> {
    let width = |t: &str, pt: f64| -> Result<i32, String> {
        let font = (FONT, pt).into_font();
        Ok(area
            .estimate_text_size(t, &font.clone().into_text_style(area))
            .map_err(err)?
            .0 as i32)
    };
    let full = width(title, pt)?;
    if full <= width_px {
        return Ok((title.to_string(), pt));
    }
    let smaller = (pt * width_px as f64 / full as f64).max(0.6 * pt);
    let mut t: Vec<char> = title.chars().collect();
    let mut text = title.to_string();
    while width(&text, smaller)? > width_px && t.len() > 1 {
        t.pop();
        text = format!("{}…", t.iter().collect::<String>().trim_end());
    }
    Ok((text, smaller))
}
