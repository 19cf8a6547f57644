//! Measured centres of gravity: the input of the CG-model fit.
//!
//! CSV columns (header names, any order): `ep` (a label), `payload_kg`, `boom_angle_deg` (the
//! angle the machine's sensor reports), `extension_m`, `x_m`, `y_m`, `z_m` (the CG of machine
//! and payload, machine frame) and `use_in_fit` (`true`/`false`; rows left out are still
//! reported). `machines/reference-table4.csv` holds the paper's Table 4 in this form.

use std::path::{Path, PathBuf};

use nalgebra::Point3;

use crate::error::MachineError;
use crate::table::Csv;

/// The paper's Table 4 (`machines/reference-table4.csv`), compiled in.
pub const REFERENCE_TABLE4_CSV: &str = include_str!("../../../machines/reference-table4.csv");

/// One measured configuration and its CG.
#[derive(Clone, Debug, PartialEq)]
pub struct CgObservation {
    /// Row label (`ep` column), e.g. `1` for EP-1.
    pub label: String,
    /// Payload on the forks, kg.
    pub payload_kg: f64,
    /// Boom angle as the sensor reports it, rad (before the angle map).
    pub boom_angle_rad: f64,
    /// Telescopic extension, m.
    pub extension_m: f64,
    /// Measured CG of machine + payload, machine frame, m.
    pub cg_m: Point3<f64>,
    /// Whether the row enters the fit.
    pub use_in_fit: bool,
}

impl CgObservation {
    /// `EP-<n>` for numeric labels, the label itself otherwise.
    pub fn display_label(&self) -> String {
        if !self.label.is_empty() && self.label.bytes().all(|b| b.is_ascii_digit()) {
            format!("EP-{}", self.label)
        } else {
            self.label.clone()
        }
    }
}

/// A table of measured CGs.
#[derive(Clone, Debug, PartialEq)]
pub struct CgTable {
    /// Where it was read from (used in messages and reports).
    pub path: PathBuf,
    /// The rows, in file order.
    pub rows: Vec<CgObservation>,
}

impl CgTable {
    /// Reads a CG table.
    pub fn load(path: &Path) -> Result<CgTable, MachineError> {
        CgTable::from_csv(&Csv::load(path)?)
    }

    /// Parses CG-table text; `path` is for messages.
    pub fn from_csv_str(text: &str, path: &Path) -> Result<CgTable, MachineError> {
        CgTable::from_csv(&Csv::parse(text, path)?)
    }

    /// The paper's Table 4, EP-1…EP-12 (EP-10…12 marked `use_in_fit = false`).
    pub fn reference_table4() -> CgTable {
        CgTable::from_csv_str(
            REFERENCE_TABLE4_CSV,
            Path::new("machines/reference-table4.csv"),
        )
        .expect("machines/reference-table4.csv is valid (tested)")
    }

    fn from_csv(csv: &Csv) -> Result<CgTable, MachineError> {
        csv.require(&[
            "ep",
            "payload_kg",
            "boom_angle_deg",
            "extension_m",
            "x_m",
            "y_m",
            "z_m",
            "use_in_fit",
        ])?;
        let rows = csv
            .rows()
            .map(|r| {
                Ok(CgObservation {
                    label: r.text("ep")?.to_string(),
                    payload_kg: r.number("payload_kg", 0.0, 1.0e5)?,
                    boom_angle_rad: r.number("boom_angle_deg", -90.0, 90.0)?.to_radians(),
                    extension_m: r.number("extension_m", -0.1, 30.0)?,
                    cg_m: Point3::new(
                        r.number("x_m", -20.0, 20.0)?,
                        r.number("y_m", -5.0, 5.0)?,
                        r.number("z_m", 0.0, 20.0)?,
                    ),
                    use_in_fit: r.flag("use_in_fit")?,
                })
            })
            .collect::<Result<Vec<_>, MachineError>>()?;
        Ok(CgTable {
            path: csv.path().to_path_buf(),
            rows,
        })
    }

    /// The rows that enter the fit.
    pub fn fit_rows(&self) -> impl Iterator<Item = &CgObservation> {
        self.rows.iter().filter(|r| r.use_in_fit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn table4_is_read_as_printed() {
        let t = CgTable::reference_table4();
        assert_eq!(t.rows.len(), 12);
        assert_eq!(t.fit_rows().count(), 9);
        let ep1 = &t.rows[0];
        assert_eq!(ep1.display_label(), "EP-1");
        assert_eq!(ep1.cg_m, Point3::new(0.7632, -0.0617, 0.7035));
        let ep12 = &t.rows[11];
        assert_eq!(ep12.payload_kg, 1600.0);
        assert_relative_eq!(ep12.boom_angle_rad, 62f64.to_radians());
        assert_eq!(ep12.extension_m, 1.24);
        assert_eq!(ep12.cg_m, Point3::new(1.2401, -0.0644, 2.9808));
        assert!(!ep12.use_in_fit);
        // The printed laden Y is always right of the unladen one (payload off the centre line).
        for (u, l) in [(0, 2), (1, 3), (4, 6), (5, 7), (8, 10), (9, 11)] {
            assert!(t.rows[l].cg_m.y < t.rows[u].cg_m.y);
        }
    }

    #[test]
    fn bad_cells_are_reported_with_their_line() {
        let text = "ep,payload_kg,boom_angle_deg,extension_m,x_m,y_m,z_m,use_in_fit\n\
                    a,0,-10,0,0.7,-0.06,0.7,maybe\n";
        let e = CgTable::from_csv_str(text, Path::new("m.csv")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "m.csv:2: column `use_in_fit`: `maybe` is not true or false"
        );
        let e = CgTable::from_csv_str("ep,x_m\n1,2\n", Path::new("m.csv")).unwrap_err();
        assert!(e.to_string().contains("missing column `payload_kg`"));
    }
}
