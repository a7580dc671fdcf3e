//! The storyboard's act list: which act flies, and previous / restart / next act (also
//! PgUp, R and PgDn), for a lecturer who paces the talk.

use egui::RichText;

use super::state::AppState;

/// The act list and its buttons, while a storyboard plays (nothing otherwise).
pub fn act_controls(ui: &mut egui::Ui, state: &mut AppState) {
    let Some((titles, current)) = state.story.act_titles() else {
        return;
    };
    ui.add_space(4.0);
    ui.separator();
    ui.label(
        RichText::new(format!(
            "Storyboard: act {} of {}",
            current + 1,
            titles.len()
        ))
        .strong(),
    );
    let mut go = None;
    for (k, title) in titles.iter().enumerate() {
        let r = ui
            .add(egui::Button::selectable(k == current, format!("{}. {title}", k + 1)).wrap())
            .on_hover_text(title.as_str());
        state.panels.widget_rects.insert(format!("act.{k}"), r.rect);
        if r.clicked() {
            go = Some(k);
        }
    }
    ui.horizontal(|ui| {
        let buttons = [
            (
                "prev",
                "< prev",
                "the previous act (PgUp)",
                current.saturating_sub(1),
            ),
            (
                "restart",
                "restart",
                "this act again from its start (R)",
                current,
            ),
            ("next", "next >", "the next act (PgDn)", current + 1),
        ];
        for (id, label, hint, to) in buttons {
            let enabled = to < titles.len();
            let r = ui
                .add_enabled(enabled, egui::Button::new(label))
                .on_hover_text(hint);
            state
                .panels
                .widget_rects
                .insert(format!("act.{id}"), r.rect);
            if r.clicked() {
                go = Some(to);
            }
        }
    });
    if let Some(k) = go {
        state.go_to_act(k);
    }
}
