//! The default layout: the 2D world on the left; on the right the fleet metrics, the
//! robots' speeds and the event log, stacked; the blueprint and selection side panels
//! collapsed and the time panel down to its play bar, so the views get the window. The
//! two plots span the whole run: the viewer's own default follows the time cursor with
//! a window of the last stretch of it.

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_log_types::{BlueprintActivationCommand, StoreId};
use rerun::external::re_sdk_types::blueprint::archetypes::TimeAxis;
use rerun::external::re_sdk_types::blueprint::components::TimeRange;
use rerun::external::re_sdk_types::datatypes::{self, TimeRangeBoundary};
use rerun::log::LogMsg;
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder, RecordingStreamResult};

/// The layout a newcomer sees first, and the blueprint paths of its two plots.
fn layout() -> (Blueprint, [EntityPath; 2]) {
    let world = Spatial2DView::new("World").with_origin("/world");
    let metrics = plot(TimeSeriesView::new("Formation error, heading spread, separation").with_origin("/metrics"));
    let speeds = plot(TimeSeriesView::new("Commanded v and w").with_origin("/plots"));
    let paths = [metrics.1, speeds.1];
    let events = TextLogView::new("Events").with_origin("/events");
    let right = Vertical::new([metrics.0, speeds.0, events.into()]).with_row_shares([0.4, 0.35, 0.25]);
    let blueprint = Blueprint::new(Horizontal::new([world.into(), right.into()]).with_column_shares([0.6, 0.4]))
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_state(PanelState::Collapsed));
    (blueprint, paths)
}

/// `view` as a container entry, with its path in the blueprint.
fn plot(view: TimeSeriesView) -> (ContainerLike, EntityPath) {
    let entry = ContainerLike::from(view);
    let path = match &entry {
        ContainerLike::View(v) => v.blueprint_path(),
        _ => unreachable!("a view converts to ContainerLike::View"),
    };
    (entry, path)
}

/// Sends the default layout to `rec` and makes it the active and default one.
///
/// The SDK's blueprint API of 0.36 has no setter for a plot's time axis, so the layout is
/// captured as the API writes it and sent with one more entry in the same blueprint
/// store: each plot's `TimeAxis`, whose view range is the whole timeline.
pub fn send_default(rec: &RecordingStream) -> RecordingStreamResult<()> {
    let app_id = rec
        .store_info()
        .map_or_else(|| "mesh".into(), |info| info.application_id().clone());
    let (blueprint, plots) = layout();
    let (capture, written) = RecordingStreamBuilder::new(app_id.clone()).memory()?;
    blueprint.send(&capture, BlueprintActivation::default())?;
    let mut messages: Vec<LogMsg> = written
        .take()
        .into_iter()
        .filter(|m| !matches!(m, LogMsg::BlueprintActivationCommand(_)) && m.store_id().is_blueprint())
        .collect();
    let Some(blueprint_id) = messages.first().map(|m| m.store_id().clone()) else {
        return Ok(());
    };
    messages.extend(time_axes(&app_id, &blueprint_id, &plots)?);
    rec.send_blueprint(
        messages,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}

/// The `TimeAxis` of each plot at `plots`, over the whole timeline, in blueprint store
/// `blueprint_id`.
fn time_axes(
    app_id: &rerun::external::re_log_types::ApplicationId,
    blueprint_id: &StoreId,
    plots: &[EntityPath],
) -> RecordingStreamResult<Vec<LogMsg>> {
    let (props, written) = RecordingStreamBuilder::new(app_id.clone())
        .recording_id(blueprint_id.recording_id().clone())
        .blueprint()
        .memory()?;
    // The blueprint API writes every entry at this time.
    props.set_time_sequence("blueprint", 0);
    let whole_run = TimeRange(datatypes::TimeRange {
        start: TimeRangeBoundary::Infinite,
        end: TimeRangeBoundary::Infinite,
    });
    for path in plots {
        props.log(format!("{path}/TimeAxis"), &TimeAxis::new().with_view_range(whole_run))?;
    }
    Ok(written
        .take()
        .into_iter()
        .filter(|m| matches!(m, LogMsg::ArrowMsg(..)))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_goes_out_in_one_blueprint_store_with_the_plots_time_axes() {
        let (rec, written) = RecordingStreamBuilder::new("mesh-test").memory().unwrap();
        send_default(&rec).unwrap();
        rec.flush_blocking().unwrap();
        let messages = written.take();
        let blueprint_stores: std::collections::BTreeSet<String> = messages
            .iter()
            .filter(|m| m.store_id().is_blueprint())
            .map(|m| m.store_id().to_string())
            .collect();
        assert_eq!(blueprint_stores.len(), 1, "{blueprint_stores:?}");
        let activation = messages
            .iter()
            .find_map(|m| match m {
                LogMsg::BlueprintActivationCommand(c) => Some(c),
                _ => None,
            })
            .expect("an activation command");
        assert!(activation.make_active && activation.make_default);
        assert_eq!(Some(&activation.blueprint_id.to_string()), blueprint_stores.first());
        let axes = messages
            .iter()
            .filter_map(|m| match m {
                LogMsg::ArrowMsg(id, arrow) if id.is_blueprint() => Some(format!("{:?}", arrow.batch.schema())),
                _ => None,
            })
            .filter(|schema| schema.contains("TimeAxis:view_range"))
            .count();
        assert_eq!(axes, 2, "one time axis per plot");
    }
}
