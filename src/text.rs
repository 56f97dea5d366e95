//! Numbers as text: the one place that decides how a number is written, so
//! that every table, message and file of one kind writes it alike.
//!
//! - [`table`]: CSV tables and text summaries' full-precision values (every
//!   CSV of `analyze`, `study report` and `plot` alike): the shortest text
//!   that reads back as the same f64, plain in [1e-3, 1e6), in exponent form
//!   outside.
//! - [`exact`]: the viewers' formats (XYZ, VTU/PVD): always exponent form,
//!   the shortest that reads back as the same f64.
//! - [`message`]: a value quoted in an error message: as written when short,
//!   in exponent form when its plain form would be long.
//! - [`sig`]: a value rounded for a person (summaries, figures, the report's
//!   page), to a number of significant digits.

/// A number for CSV and text tables: the shortest round-trip text, plain in
/// [1e-3, 1e6), scientific otherwise (`0` for zero).
pub fn table(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// An optional number for a CSV field: empty when undefined.
pub fn table_opt(v: Option<f64>) -> String {
    v.map(table).unwrap_or_default()
}

/// `{:e}`: the shortest text that reads back as the same f64, in exponent
/// form so that no value needs hundreds of digits.
pub fn exact(v: f64) -> String {
    format!("{v:e}")
}

/// A number for a message: as written when short, in exponent form when
/// its plain form would be long (1e300, not three hundred digits).
pub fn message(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() > 16 {
        format!("{v:e}")
    } else {
        plain
    }
}

/// A number with `digits` significant digits, for a person: plain for
/// magnitudes 1e-3 to 1e6, scientific outside.
pub fn sig(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let e = libm::floor(libm::log10(v.abs())) as i32;
    if (-3..6).contains(&e) {
        let dec = (digits as i32 - 1 - e).max(0) as usize;
        format!("{v:.dec$}")
    } else {
        format!("{:.*e}", digits.saturating_sub(1), v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_writes_a_number_its_one_way_and_tables_read_back_exactly() {
        for v in [0.1, 1e-3, 123_456.7, 2.5e-7, 6.02e23, -0.2, 300.0] {
            assert_eq!(table(v).parse::<f64>().unwrap(), v);
            assert_eq!(exact(v).parse::<f64>().unwrap(), v);
        }
        assert_eq!(table(300.0), "300");
        assert_eq!(table(2.5e-7), "2.5e-7");
        assert_eq!(table(0.0), "0");
        assert_eq!(table_opt(None), "");
        assert_eq!(exact(300.0), "3e2");
        assert_eq!(message(1e300), "1e300");
        assert_eq!(message(-5.0), "-5");
        assert_eq!(sig(0.012345, 3), "0.0123");
        assert_eq!(sig(6.02e23, 3), "6.02e23");
    }

    /// The committed reports' CSV tables are written in the one table style
    /// (every number field as [`table`] writes its value).
    #[test]
    fn the_committed_report_tables_are_in_the_table_style() {
        let files = [
            include_str!("../docs/reproduction/quick/groups.csv"),
            include_str!("../docs/reproduction/quick/points.csv"),
            include_str!("../docs/reproduction/quick/controls.csv"),
            include_str!("../docs/reproduction/quick/missing.csv"),
            include_str!("../docs/reproduction/paper-high-R/groups.csv"),
            include_str!("../docs/reproduction/paper-high-R/points.csv"),
            include_str!("../docs/reproduction/paper-high-R/controls.csv"),
            include_str!("../docs/reproduction/paper-high-R/missing.csv"),
        ];
        let mut numbers = 0;
        for text in files {
            for line in text.lines().skip(1) {
                // Numbers never need quoting; quoted text fields are skipped whole.
                for f in line.split(',').filter(|f| !f.contains('"')) {
                    if let Ok(v) = f.parse::<f64>() {
                        if f.chars().all(|c| c.is_ascii_hexdigit()) && f.len() >= 16 {
                            continue; // a point id
                        }
                        assert_eq!(table(v), f, "{line}");
                        numbers += 1;
                    }
                }
            }
        }
        assert!(numbers > 500, "{numbers}");
    }
}
