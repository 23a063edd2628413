//! How each agent mode is named and drawn: one table for `events.csv`, Foxglove, the ROS 2
//! markers, the figures and `view.html`, which had three palettes of their own.

use ipc::Mode;

/// One mode's names and colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeStyle {
    pub mode: Mode,
    /// Its name in outputs (`sees_target`, …).
    pub name: &'static str,
    /// Its name in a legend (`sees the target`, …).
    pub label: &'static str,
    /// sRGB.
    pub rgb: [u8; 3],
}

/// Every mode, in the order of its value.
pub const MODE_STYLES: [ModeStyle; 8] = [
    ModeStyle { mode: Mode::SeesTarget, name: "sees_target", label: "sees the target", rgb: [33, 161, 64] },
    ModeStyle { mode: Mode::FollowsBeacon, name: "follows_beacon", label: "follows a beacon", rgb: [41, 99, 219] },
    ModeStyle { mode: Mode::Blind, name: "blind", label: "blind", rgb: [237, 140, 26] },
    ModeStyle { mode: Mode::Prescribed, name: "prescribed", label: "prescribed", rgb: [140, 77, 191] },
    ModeStyle { mode: Mode::Stopped, name: "stopped", label: "stopped", rgb: [0, 153, 153] },
    ModeStyle { mode: Mode::Frozen, name: "frozen", label: "frozen", rgb: [204, 26, 26] },
    ModeStyle { mode: Mode::Parked, name: "parked", label: "parked", rgb: [128, 128, 128] },
    ModeStyle { mode: Mode::Searching, name: "searching", label: "searching", rgb: [196, 28, 125] },
];

/// The colours of an agent's own declared modes (`ipc::FIRST_DECLARED_MODE` + k), unlike the
/// report's and each other: what every view draws them with, whatever their names.
pub const DECLARED_RGB: [[u8; 3]; ipc::MAX_DECLARED_MODES] = [
    [0, 114, 178],
    [230, 159, 0],
    [86, 180, 233],
    [153, 102, 51],
    [102, 204, 0],
    [255, 102, 178],
    [0, 0, 128],
    [204, 204, 0],
];

/// The colour of a mode that is none of [`MODE_STYLES`] (a damaged frame): the parked grey.
const UNKNOWN_RGB: [u8; 3] = [128, 128, 128];

/// The style of mode value `mode`, if it is one.
pub fn style_of(mode: u8) -> Option<&'static ModeStyle> {
    MODE_STYLES.get(mode as usize).filter(|s| s.mode as u8 == mode)
}

/// The name of [`super::MrvFrame::mode`] (`ipc::Mode`) in outputs: `sees_target`, `follows_beacon`, …
pub fn mode_name(mode: u8) -> &'static str {
    style_of(mode).map_or("unknown", |s| s.name)
}

/// The colour of a mode in every view: RGB of [`MODE_STYLES`], or of [`DECLARED_RGB`] for an
/// agent's own mode.
pub fn mode_rgb(mode: u8) -> [u8; 3] {
    if let Some(k) = mode.checked_sub(ipc::FIRST_DECLARED_MODE) {
        return DECLARED_RGB.get(k as usize).copied().unwrap_or(UNKNOWN_RGB);
    }
    style_of(mode).map_or(UNKNOWN_RGB, |s| s.rgb)
}

/// [`mode_rgb`] as RGBA in 0..1 (Foxglove, ROS 2 markers).
pub fn mode_rgba(mode: u8) -> [f64; 4] {
    let [r, g, b] = mode_rgb(mode);
    [f64::from(r) / 255.0, f64::from(g) / 255.0, f64::from(b) / 255.0, 1.0]
}

/// [`mode_rgb`] as `#rrggbb` (the viewer).
pub fn mode_hex(mode: u8) -> String {
    let [r, g, b] = mode_rgb(mode);
    format!("#{r:02x}{g:02x}{b:02x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_mode_has_one_style_at_its_value_and_its_own_colour() {
        assert_eq!(MODE_STYLES.len(), Mode::VARIANTS.len());
        for (k, v) in Mode::VARIANTS.iter().enumerate() {
            let s = &MODE_STYLES[k];
            assert_eq!(s.mode as u32, v.value, "{}", v.name);
            assert_eq!(style_of(v.value as u8), Some(s));
        }
        for (i, a) in MODE_STYLES.iter().enumerate() {
            for b in &MODE_STYLES[i + 1..] {
                assert_ne!(a.rgb, b.rgb, "{} and {} look alike", a.name, b.name);
            }
        }
        for (k, own) in DECLARED_RGB.iter().enumerate() {
            assert!(MODE_STYLES.iter().all(|s| s.rgb != *own), "declared mode {k} looks like a built-in one");
            assert!(DECLARED_RGB[k + 1..].iter().all(|o| o != own), "declared modes {k} and a later one look alike");
            assert_eq!(mode_rgb(ipc::FIRST_DECLARED_MODE + k as u8), *own);
        }
        assert_eq!(mode_rgb(200), UNKNOWN_RGB);
        assert_eq!(mode_name(200), "unknown");
        assert_eq!(mode_hex(Mode::Frozen as u8), "#cc1a1a");
    }
}
