//! The default layout: the 2D world on the left; on the right the fleet metrics, the
//! robots' speeds and the event log, stacked; the blueprint and selection side panels
//! collapsed and the time panel down to its play bar, so the views get the window.

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView, TextLogView, TimePanel, TimeSeriesView,
    Vertical,
};

/// The layout a newcomer sees first.
pub fn default_blueprint() -> Blueprint {
    let world = Spatial2DView::new("World").with_origin("/world");
    let metrics = TimeSeriesView::new("Formation error, heading spread, separation").with_origin("/metrics");
    let speeds = TimeSeriesView::new("Commanded v and w").with_origin("/plots");
    let events = TextLogView::new("Events").with_origin("/events");
    let right = Vertical::new([metrics.into(), speeds.into(), events.into()]).with_row_shares([0.4, 0.35, 0.25]);
    Blueprint::new(Horizontal::new([world.into(), right.into()]).with_column_shares([0.6, 0.4]))
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_state(PanelState::Collapsed))
}
