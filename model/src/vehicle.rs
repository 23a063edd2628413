//! Vehicle parameters of a two-track MRV (report, Eq. 1 and Fig. 7).

use serde::{Deserialize, Serialize};

/// Geometry of one MRV. All lengths in the report's length unit (m in this code).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vehicle {
    /// `R_r`: right track radius (m). Fig. 10 run: 0.5.
    pub track_radius_right: f64,
    /// `R_l`: left track radius (m). Fig. 10 run: 0.5.
    pub track_radius_left: f64,
    /// `R_w`: distance between the two tracks (m). Fig. 10 run: 2.
    pub track_base: f64,
    /// `r_b`: outermost radius of the MRV body (m), used by the repulsive potential (Eq. 44) and
    /// to count collisions. Fig. 10 run: 1.
    pub body_radius: f64,
}

impl Default for Vehicle {
    /// The vehicle of the report's Fig. 10 run.
    fn default() -> Self {
        Self { track_radius_right: 0.5, track_radius_left: 0.5, track_base: 2.0, body_radius: 1.0 }
    }
}
