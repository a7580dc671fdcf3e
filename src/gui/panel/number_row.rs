//! The numeric row every section uses: a labelled slider with a typed entry beside it, and
//! the formatting and parsing of the entry's text.

use std::ops::RangeInclusive;

use egui::RichText;

use super::WARN;
use crate::gui::sliders::{self, Travel};
use crate::gui::state::{Panels, Status};

/// Format a number for an entry field: up to six significant digits, so typed values keep
/// their precision (12.3456 stays 12.3456), trailing zeros dropped.
pub fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-4..1e7).contains(&a) {
        return format!("{x:.5e}")
            .replace("0e", "e")
            .replace(".0000e", "e")
            .to_string();
    }
    let digits = (5 - a.log10().floor() as i32).clamp(0, 9) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A value for reading, not editing: three significant digits, with the SI prefix (m, µ,
/// n) that brings a value under 1 into 1–1000 when it has a `unit` ("4 mm", "135 N",
/// "0.25 %" with no unit); never a long float ("134.89628825916532").
pub fn fmt_si(x: f64, unit: &str) -> String {
    let with_unit = |s: String, prefix: &str| {
        if unit.is_empty() {
            s
        } else {
            format!("{s} {prefix}{unit}")
        }
    };
    if !x.is_finite() {
        return with_unit(format!("{x}"), "");
    }
    let (k, prefix) = if unit.is_empty() {
        (1.0, "")
    } else {
        squat_render::overlay::si_prefix(x.abs())
    };
    with_unit(crate::gui::ab_runs::sig3(x * k), prefix)
}

/// Parse a typed value: finite numbers only, clamped into `range`. Returns the value and
/// whether it was clamped, or why it was refused.
pub fn parse_number(text: &str, range: &RangeInclusive<f64>) -> Result<(f64, bool), String> {
    let t = text.trim();
    let x: f64 = t.parse().map_err(|_| format!("`{t}` is not a number"))?;
    if !x.is_finite() {
        return Err(format!("`{t}` is not a finite number"));
    }
    let c = x.clamp(*range.start(), *range.end());
    Ok((c, c != x))
}

/// Width of the label column in front of a row's slider, points.
const LABEL_W: f32 = 56.0;

/// What a numeric row edits.
pub(super) struct NumSpec<'a> {
    pub(super) key: &'a str,
    pub(super) label: &'a str,
    pub(super) hint: &'a str,
    pub(super) range: RangeInclusive<f64>,
    /// Logarithmic travel ([`sliders::Travel`]); `None`: a linear slider over `range`.
    pub(super) travel: Option<Travel>,
    /// Draw the row in the warning colour (the loop is unstable).
    pub(super) warn: bool,
}

/// A labelled slider with a typed entry beside it. The slider clamps; the entry accepts
/// finite numbers only (clamped into range, refusals reported in `status`). Returns whether
/// the value changed.
pub(super) fn number_row(
    ui: &mut egui::Ui,
    panels: &mut Panels,
    status: &mut Option<Status>,
    spec: &NumSpec<'_>,
    value: &mut f64,
) -> bool {
    let (texts, rects) = (&mut panels.field_text, &mut panels.widget_rects);
    let before = *value;
    if !value.is_finite() {
        *value = *spec.range.start();
    }
    let mut label = RichText::new(spec.label);
    if spec.warn {
        label = label.color(WARN);
    }
    // A label wider than its column gets a line of its own above the slider: never cut
    // short ("positio…"), whatever the panel's width.
    let font = egui::TextStyle::Body.resolve(ui.style());
    let label_w = ui
        .painter()
        .layout_no_wrap(spec.label.to_owned(), font, egui::Color32::WHITE)
        .size()
        .x;
    let own_line = label_w > LABEL_W;
    if own_line {
        let r = ui
            .add(egui::Label::new(label.clone()).wrap())
            .on_hover_text(spec.hint);
        rects.insert(format!("{}.label", spec.key), r.rect);
    }
    ui.horizontal(|ui| {
        if spec.warn {
            let v = ui.visuals_mut();
            v.selection.bg_fill = WARN;
            v.widgets.inactive.bg_fill = WARN.gamma_multiply(0.6);
            v.widgets.inactive.fg_stroke.color = WARN;
        }
        if !own_line {
            let r = ui
                .add_sized([LABEL_W, 18.0], egui::Label::new(label))
                .on_hover_text(spec.hint);
            rects.insert(format!("{}.label", spec.key), r.rect);
        }
        let id = egui::Id::unique(("squat-num", spec.key));
        let text_w = 56.0;
        ui.spacing_mut().slider_width = (ui.available_width() - text_w - 8.0).max(40.0);
        let slider = match &spec.travel {
            Some(t) => sliders::slider(ui, t, value),
            None => ui.add(
                egui::Slider::new(value, spec.range.clone())
                    .show_value(false)
                    .clamping(egui::SliderClamping::Always),
            ),
        };
        let slider = if spec.warn {
            slider.on_hover_text(
                "the loop analysis predicts a failing flight and its reason names this gain: unstable, saturating or chattering (see Loops)",
            )
        } else {
            slider.on_hover_text(spec.hint)
        };
        rects.insert(format!("{}.slider", spec.key), slider.rect);
        if spec.warn {
            // Which rows are warned, for automation and tests.
            rects.insert(format!("{}.warn", spec.key), slider.rect);
        }
        let focused_before = ui.memory(|m| m.has_focus(id));
        let text = texts.entry(spec.key.to_string()).or_default();
        if !focused_before {
            *text = fmt_num(*value);
        }
        let edit = ui.add(
            egui::TextEdit::singleline(text)
                .id(id)
                .desired_width(text_w),
        );
        rects.insert(format!("{}.text", spec.key), edit.rect);
        // Leaving the field without editing it keeps the exact value (the text is rounded).
        if edit.lost_focus() && *text != fmt_num(*value) {
            match parse_number(text, &spec.range) {
                Ok((x, clamped)) => {
                    *value = x;
                    if clamped {
                        *status = Some(Status {
                            text: format!("{}: clamped to {}", spec.label, fmt_num(x)),
                            is_error: false,
                        });
                    }
                }
                Err(e) => {
                    *status = Some(Status {
                        text: format!("{}: {e}; kept {}", spec.label, fmt_num(*value)),
                        is_error: true,
                    });
                }
            }
            *text = fmt_num(*value);
        }
    });
    *value != before
}
