//! Storyboard captions: large text on a dark band across the view, for the exporter and
//! the GUI, placed where they do not hide the vehicle.

/// Captions, large, on a dark band across the view (`ui.max_rect()`): along its bottom,
/// or along its top when `vehicle_px` (the vehicle's position on screen, in points) lies
/// in the lower half, so the band never covers the vehicle. The band stays inside the
/// view, so whatever lies outside it (the GUI's timeline) stays visible.
pub fn captions_ui(ui: &mut egui::Ui, captions: &[String], vehicle_px: Option<egui::Pos2>) {
    captions_ui_clear_of(ui, captions, vehicle_px, &[]);
}

/// [`captions_ui`] that also keeps clear of `keep_clear` (labels drawn in the view's
/// corners, such as a storyboard video's act title): a band at the top starts below those
/// in the view's upper half, a band at the bottom ends above those in its lower half.
/// Returns the band's rect (`None` without captions).
pub fn captions_ui_clear_of(
    ui: &mut egui::Ui,
    captions: &[String],
    vehicle_px: Option<egui::Pos2>,
    keep_clear: &[egui::Rect],
) -> Option<egui::Rect> {
    if captions.is_empty() {
        return None;
    }
    let view = ui.max_rect();
    let size = (view.height() / 18.0).clamp(12.0, 48.0);
    let width = view.width() * 0.9;
    let margin = 0.04 * view.height();
    let gap = 0.5 * margin;
    let at_top = vehicle_px.is_some_and(|p| p.y > view.center().y);
    let band_x = egui::Rangef::new(view.center().x - width / 2.0, view.center().x + width / 2.0);
    let in_band = |r: &&egui::Rect| r.x_range().intersects(band_x);
    let (pivot, pos) = if at_top {
        let below = keep_clear
            .iter()
            .filter(in_band)
            .filter(|r| r.center().y < view.center().y)
            .fold(view.top() + margin, |y, r| y.max(r.bottom() + gap));
        (egui::Align2::CENTER_TOP, egui::pos2(view.center().x, below))
    } else {
        let above = keep_clear
            .iter()
            .filter(in_band)
            .filter(|r| r.center().y >= view.center().y)
            .fold(view.bottom() - margin, |y, r| y.min(r.top() - gap));
        (
            egui::Align2::CENTER_BOTTOM,
            egui::pos2(view.center().x, above),
        )
    };
    let shown = egui::Area::new(egui::Id::unique("squat-story-captions"))
        .pivot(pivot)
        .fixed_pos(pos)
        .fade_in(false)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            ui.set_width(width);
            egui::Frame::new()
                .fill(egui::Color32::from_rgba_unmultiplied(15, 18, 24, 200))
                .corner_radius(6.0)
                .inner_margin(egui::Margin::symmetric(12, 8))
                .show(ui, |ui| {
                    ui.set_width(width - 24.0);
                    for c in captions {
                        ui.label(
                            egui::RichText::new(c)
                                .size(size)
                                .color(egui::Color32::from_rgb(250, 250, 250)),
                        );
                    }
                });
        });
    Some(shown.response.rect)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The band's rect for a 1280×720 view with a 240×70 label in the top-left corner,
    /// the vehicle at `vehicle_y`, keeping clear of the label or not.
    fn band(vehicle_y: f32, clear: bool) -> (egui::Rect, egui::Rect) {
        let ctx = egui::Context::default();
        let title = egui::Rect::from_min_size(egui::pos2(8.0, 8.0), egui::vec2(240.0, 70.0));
        let mut out = None;
        for _ in 0..2 {
            let raw = egui::RawInput {
                screen_rect: Some(egui::Rect::from_min_size(
                    egui::Pos2::ZERO,
                    egui::vec2(1280.0, 720.0),
                )),
                ..Default::default()
            };
            let _ = ctx.run_ui(raw, |ui| {
                let keep: &[egui::Rect] = if clear { &[title] } else { &[] };
                let captions = ["a caption of a few words".to_string()];
                out = captions_ui_clear_of(ui, &captions, Some(egui::pos2(640.0, vehicle_y)), keep);
            });
        }
        (out.expect("a band"), title)
    }

    #[test]
    fn captions_at_the_top_start_below_the_corner_label() {
        // The vehicle low in the view: the band goes to the top, under the label.
        let (b, title) = band(600.0, true);
        assert!(!b.intersects(title), "{b:?} covers {title:?}");
        assert!(b.top() < 130.0 && b.top() >= title.bottom(), "{b:?}");
        assert!(b.bottom() < 600.0, "{b:?} reaches the vehicle");
        // Without the label to keep clear of, the band would cover it.
        let (b, title) = band(600.0, false);
        assert!(b.intersects(title), "{b:?}");
        // The vehicle high: the band stays at the bottom, clear of the label anyway.
        let (b, title) = band(100.0, true);
        assert!(b.bottom() > 650.0 && !b.intersects(title), "{b:?}");
    }
}
