//! Storyboard captions: large text on a dark band over the lower part of a view, for the
//! exporter and the GUI.

/// Captions, large, on a dark band across the lower part of the picture.
pub fn captions_ui(ui: &mut egui::Ui, captions: &[String]) {
    if captions.is_empty() {
        return;
    }
    let screen = ui.max_rect();
    let size = (screen.height() / 18.0).clamp(12.0, 48.0);
    let width = screen.width() * 0.9;
    egui::Area::new(egui::Id::unique("squat-story-captions"))
        .anchor(
            egui::Align2::CENTER_BOTTOM,
            egui::vec2(0.0, -0.04 * screen.height()),
        )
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
