//! The simulated bodies: unicycles under a zero-order-held command.

use mesh_node::Pose;
use mesh_node::control::angle::wrap;

/// Advances `pose` by `dt_s` under a constant `(v, w)`, integrating the unicycle (23)
/// exactly (an arc, or a straight line when `w` is zero).
pub fn integrate(pose: &mut Pose, v_mps: f64, w_radps: f64, dt_s: f64) {
    let th = pose.heading_rad;
    let dth = w_radps * dt_s;
    if dth.abs() < 1e-9 {
        pose.position_m.x += v_mps * dt_s * th.cos();
        pose.position_m.y += v_mps * dt_s * th.sin();
    } else {
        let r = v_mps / w_radps;
        pose.position_m.x += r * ((th + dth).sin() - th.sin());
        pose.position_m.y -= r * ((th + dth).cos() - th.cos());
    }
    pose.heading_rad = wrap(th + dth);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn a_quarter_circle_ends_where_geometry_says() {
        let mut p = Pose::new(0.0, 0.0, 0.0);
        integrate(&mut p, 1.0, 1.0, PI / 2.0);
        assert!((p.position_m.x - 1.0).abs() < 1e-12 && (p.position_m.y - 1.0).abs() < 1e-12);
        assert!((p.heading_rad - PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn straight_line_and_turn_in_place() {
        let mut p = Pose::new(0.0, 0.0, PI / 2.0);
        integrate(&mut p, 2.0, 0.0, 0.5);
        assert!(p.position_m.x.abs() < 1e-12 && (p.position_m.y - 1.0).abs() < 1e-12);
        integrate(&mut p, 0.0, PI, 1.0);
        assert!((p.heading_rad + PI / 2.0).abs() < 1e-12 && (p.position_m.y - 1.0).abs() < 1e-12);
    }
}
