//! Colours: a distinct one per robot, and the paper's yellow for avoidance.

/// The highlight of robots in avoidance mode (the paper's yellow).
pub const AVOIDING: [u8; 3] = [255, 200, 0];
/// Formation slots.
pub const SLOT: [u8; 3] = [150, 150, 150];
/// Neighbour edges.
pub const LINK: [u8; 3] = [90, 140, 200];
/// Static obstacles.
pub const OBSTACLE: [u8; 3] = [110, 110, 110];

/// The colour of robot `index`: hues a golden angle apart, so neighbours in the list
/// differ, at a saturation and value that stay clear of the avoidance yellow's meaning.
pub fn robot(index: usize) -> [u8; 3] {
    let hue = (index as f64 * 137.507_764).rem_euclid(360.0);
    hsv_to_rgb(hue, 0.65, 0.9)
}

fn hsv_to_rgb(h_deg: f64, s: f64, v: f64) -> [u8; 3] {
    let c = v * s;
    let x = c * (1.0 - ((h_deg / 60.0).rem_euclid(2.0) - 1.0).abs());
    let m = v - c;
    let (r, g, b) = match (h_deg / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let byte = |f: f64| ((f + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    [byte(r), byte(g), byte(b)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbouring_robots_get_different_colours() {
        for i in 0..50 {
            assert_ne!(robot(i), robot(i + 1));
        }
        assert_eq!(hsv_to_rgb(0.0, 1.0, 1.0), [255, 0, 0]);
        assert_eq!(hsv_to_rgb(120.0, 1.0, 1.0), [0, 255, 0]);
    }
}
