//! Slurm's duration syntax, as `--time` takes it and `squeue` prints it.

/// Seconds in a Slurm duration: `--time` values (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH`,
/// `D-HH:MM`, `D-HH:MM:SS`) and squeue's time left (`%L`). `None` for `UNLIMITED`,
/// `INFINITE`, `NOT_SET`, `INVALID` or text that is not a duration.
pub fn slurm_duration_secs(text: &str) -> Option<f64> {
    let text = text.trim();
    let num = |s: &str| -> Option<f64> {
        (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
            .then(|| s.parse::<f64>().ok())
            .flatten()
    };
    let (days, rest) = match text.split_once('-') {
        Some((d, r)) => (Some(num(d)?), r),
        None => (None, text),
    };
    let parts: Vec<f64> = rest.split(':').map(num).collect::<Option<_>>()?;
    let secs = match (days, parts.as_slice()) {
        (None, [m]) => m * 60.0,
        (None, [m, s]) => m * 60.0 + s,
        (None, [h, m, s]) => h * 3600.0 + m * 60.0 + s,
        (Some(d), [h]) => d * 86400.0 + h * 3600.0,
        (Some(d), [h, m]) => d * 86400.0 + h * 3600.0 + m * 60.0,
        (Some(d), [h, m, s]) => d * 86400.0 + h * 3600.0 + m * 60.0 + s,
        _ => return None,
    };
    Some(secs)
}

#[cfg(test)]
mod tests {
    use super::slurm_duration_secs as d;

    #[test]
    fn slurm_durations() {
        assert_eq!(d("30"), Some(1800.0));
        assert_eq!(d("1:59"), Some(119.0));
        assert_eq!(d("01:00:00"), Some(3600.0));
        assert_eq!(d("2-12"), Some(2.0 * 86400.0 + 12.0 * 3600.0));
        assert_eq!(d("1-00:30"), Some(86400.0 + 1800.0));
        assert_eq!(d("1-02:03:04"), Some(86400.0 + 7384.0));
        for bad in [
            "UNLIMITED",
            "INVALID",
            "NOT_SET",
            "",
            "1:2:3:4",
            "-5",
            "1-",
            "a:00",
        ] {
            assert_eq!(d(bad), None, "{bad}");
        }
    }
}
