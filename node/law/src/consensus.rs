//! Virtual positions, (15)-(17).
//!
//! Robot i's virtual position is `p_i* = p_i − o_i` (`o_i` its formation offset; the
//! paper's `z_i = −o_i`). The paper's reference position is the neighbours' mean
//! `(1/deg_i) Σ_j p_j*` (18) and its reference heading the neighbours' mean heading
//! (25); here both are shared reference variables the fleet runs linear consensus on,
//! [`super::formation_reference`] and [`super::heading_reference`], which converge
//! faster on sparse graphs and cannot twist.

use nalgebra::Vector2;

/// The virtual position `p* = p − o`.
pub fn virtual_position(position_m: Vector2<f64>, offset_m: Vector2<f64>) -> Vector2<f64> {
    position_m - offset_m
}
