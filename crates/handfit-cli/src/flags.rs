//! The `track` flags checked before any frame is read, and the library's setting names
//! said as the flags the user typed.

use anyhow::{anyhow, Result};
use handfit::core::tracker::MAX_FIXED_SCALE;

use super::tracking::TrackingArgs;

/// Library setting names (as the core and vision errors print them) and the `track` flag
/// that sets each.
pub const FLAG_OF_FIELD: [(&str, &str); 6] = [
    ("recovery.min_prediction_ratio", "--recover-drift-below"),
    ("recovery.min_iou", "--recover-below"),
    ("max_hypotheses", "--max-hypotheses"),
    ("fixed_scale", "--fixed-scale"),
    ("smoother.lag", "--smooth"),
    ("pose_limits", "--pose-limits"),
];

/// `message` with every library setting name of [`FLAG_OF_FIELD`] replaced by its flag.
pub fn with_flag_names(message: &str) -> String {
    FLAG_OF_FIELD.iter().fold(message.to_string(), |m, (field, flag)| m.replace(field, flag))
}

/// Checks the numeric `track` flags before any file is read, so that a bad value is
/// reported against its flag, not against the first frame.
///
/// # Errors
/// `--fixed-scale` not positive, not finite or above [`MAX_FIXED_SCALE`];
/// `--max-hypotheses 0`; `--recover-below` or `--recover-drift-below` outside [0, 1].
pub fn check_track_flags(args: &TrackingArgs) -> Result<()> {
    if let Some(s) = args.fixed_scale {
        if !(s.is_finite() && s > 0.0 && s <= MAX_FIXED_SCALE) {
            return Err(anyhow!(
                "--fixed-scale {}: must be a positive, finite scale of at most {} (|q| = √s must stay within the prior bound 1e12)",
                handfit::core::error::format_number(s),
                handfit::core::error::format_number(MAX_FIXED_SCALE)
            ));
        }
    }
    if args.max_hypotheses == Some(0) {
        return Err(anyhow!("--max-hypotheses 0: must be at least 1 (1 disables depth hypotheses)"));
    }
    for (flag, v) in [("--recover-below", args.recover_below), ("--recover-drift-below", args.recover_drift_below)] {
        let Some(v) = v else { continue };
        if !(0.0..=1.0).contains(&v) {
            return Err(anyhow!("{flag} {}: must be in [0, 1] (0 disables)", handfit::core::error::format_number(v)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setting_names_become_flags() {
        let m = with_flag_names("invalid configuration: recovery.min_iou = 2: must be in [0, 1]");
        assert_eq!(m, "invalid configuration: --recover-below = 2: must be in [0, 1]");
        let m = with_flag_names("recovery.min_prediction_ratio = -1");
        assert!(m.starts_with("--recover-drift-below"), "{m}");
    }
}
