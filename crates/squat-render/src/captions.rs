//! Storyboard captions: large text on a dark band across the view, for the exporter and
//! the GUI, placed where they do not hide the vehicle.

/// Captions, large, on a dark band across the view (`ui.max_rect()`): along its bottom,
/// or along its top when `vehicle_px` (the vehicle's position on screen, in points) lies
/// in the lower half, so the band never covers the vehicle. The band stays inside the
/// view, so whatever lies outside it (the GUI's timeline) stays visible.
pub fn captions_ui(ui: &mut egui::Ui, captions: &[String], vehicle_px: Option<egui::Pos2>) {
    if captions.is_empty() {
        return;
    }
    let view = ui.max_rect();
    let size = (view.height() / 18.0).clamp(12.0, 48.0);
    let width = view.width() * 0.9;
    let margin = 0.04 * view.height();
    let at_top = vehicle_px.is_some_and(|p| p.y > view.center().y);
    let (pivot, pos) = if at_top {
        (
            egui::Align2::CENTER_TOP,
            egui::pos2(view.center().x, view.top() + margin),
        )
    } else {
        (
            egui::Align2::CENTER_BOTTOM,
            egui::pos2(view.center().x, view.bottom() - margin),
        )
    };
    egui::Area::new(egui::Id::unique("squat-story-captions"))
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
}
