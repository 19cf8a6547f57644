//! Load-cell calibration: the gain of `reading = gain · R_rear + offset` from configurations
//! where the reading is known, with the rear-axle reaction from the fitted mass model.
//!
//! On level ground the rear-axle reaction is statically determinate in pitch:
//! `R_rear = W·(1 − x_G/b)`, W the weight of machine + payload, x_G the CG from
//! [`MassModel::state`] and b the wheelbase.
//!
//! The table (CSV) has the columns `row` (a label), `payload_kg`, `boom_angle_deg` (sensor),
//! `extension_m`, `reading_n`, `relation` and `use_in_fit`. `relation = eq` rows read
//! `reading_n` there; `relation = ge` rows read at least `reading_n` (e.g. the boom reached
//! full extension before the cut-off) and only check the calibration. Other columns are
//! kept as a note. `machines/reference-table6-loadcell.csv` is the paper's Table 6 in this
//! form: at each cut configuration the LLMC stopped the boom, so the cell read its 2600 N
//! cut-off.
//!
//! With every reading equal (a cut-off table), gain and offset cannot be separated: the
//! offset stays at the machine file's value (0 for the reference) and only the gain is fitted,
//! by least squares on the readings: `gain = Σ(r_i − offset)·R_i / Σ R_i²`.
//!
//! For the reference machine the gain comes out at 0.468 with per-row values 0.34…0.63: close
//! to 0.5, one rear wheel's share of the rear-axle reaction (a free pivot splits it evenly on
//! level ground), which is what the paper's Section 6.1 compares with the 2600 N threshold
//! (the RL reaction). The spread is the paper's own: its cut configurations do not share one
//! modelled reaction (4.1…7.5 kN), falling with boom angle at 1600 kg.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;
use telestab_kernel::{Geometry, LoadCell, MassModel, GRAVITY_MPS2};

use crate::error::{LoadCellProblem, MachineError};
use crate::table::Csv;

/// The paper's Table 6 (`machines/reference-table6-loadcell.csv`), compiled in.
pub const REFERENCE_TABLE6_CSV: &str =
    include_str!("../../../machines/reference-table6-loadcell.csv");

/// How a row's reading relates to `reading_n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadingRelation {
    /// The cell read `reading_n`.
    Eq,
    /// The cell read at least `reading_n`.
    Ge,
}

/// One configuration with a known load-cell reading.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadCellObservation {
    /// Row label.
    pub label: String,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Sensor boom angle, rad.
    pub boom_angle_rad: f64,
    /// Extension, m.
    pub extension_m: f64,
    /// Load-cell reading, N.
    pub reading_n: f64,
    /// Whether the reading is exact or a lower bound.
    pub relation: ReadingRelation,
    /// Whether the row enters the fit (only `Eq` rows can).
    pub use_in_fit: bool,
}

/// A load-cell calibration table.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadCellTable {
    /// Where it was read from.
    pub path: PathBuf,
    /// The rows, in file order.
    pub rows: Vec<LoadCellObservation>,
}

impl LoadCellTable {
    /// Reads a table.
    pub fn load(path: &Path) -> Result<LoadCellTable, MachineError> {
        LoadCellTable::from_csv(&Csv::load(path)?)
    }

    /// Parses table text; `path` is for messages.
    pub fn from_csv_str(text: &str, path: &Path) -> Result<LoadCellTable, MachineError> {
        LoadCellTable::from_csv(&Csv::parse(text, path)?)
    }

    /// The paper's Table 6 (Test 1 cut-off configurations).
    pub fn reference_table6() -> LoadCellTable {
        LoadCellTable::from_csv_str(
            REFERENCE_TABLE6_CSV,
            Path::new("machines/reference-table6-loadcell.csv"),
        )
        .expect("machines/reference-table6-loadcell.csv is valid (tested)")
    }

    fn from_csv(csv: &Csv) -> Result<LoadCellTable, MachineError> {
        csv.require(&[
            "row",
            "payload_kg",
            "boom_angle_deg",
            "extension_m",
            "reading_n",
            "relation",
            "use_in_fit",
        ])?;
        let rows = csv
            .rows()
            .map(|r| {
                let relation = match r.choice("relation", &["eq", "ge"])? {
                    0 => ReadingRelation::Eq,
                    _ => ReadingRelation::Ge,
                };
                let use_in_fit = r.flag("use_in_fit")?;
                if use_in_fit && relation == ReadingRelation::Ge {
                    return Err(MachineError::Syntax {
                        path: csv.path().to_path_buf(),
                        line: Some(r.line()),
                        message:
                            "column `use_in_fit`: a `ge` row (a lower bound) cannot enter the fit"
                                .into(),
                    });
                }
                Ok(LoadCellObservation {
                    label: r.text("row")?.to_string(),
                    payload_kg: r.number("payload_kg", 0.0, 1.0e5)?,
                    boom_angle_rad: r.number("boom_angle_deg", -90.0, 90.0)?.to_radians(),
                    extension_m: r.number("extension_m", -0.1, 30.0)?,
                    reading_n: r.number("reading_n", -1.0e6, 1.0e6)?,
                    relation,
                    use_in_fit,
                })
            })
            .collect::<Result<Vec<_>, MachineError>>()?;
        Ok(LoadCellTable {
            path: csv.path().to_path_buf(),
            rows,
        })
    }
}

/// What to fit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LoadCellFit {
    /// The gain, with the offset held (the only choice for a cut-off table).
    #[default]
    GainOnly,
    /// Gain and offset, by linear least squares (needs readings over a range of reactions).
    GainAndOffset,
}

/// One row against the calibrated cell.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoadCellRow {
    /// Row label.
    pub label: String,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Sensor boom angle, degrees.
    pub boom_angle_deg: f64,
    /// Extension, m.
    pub extension_m: f64,
    /// Model CG x, m.
    pub cg_x_m: f64,
    /// Modelled level-ground rear-axle reaction, N.
    pub rear_reaction_n: f64,
    /// The table's reading, N.
    pub reading_n: f64,
    /// Exact or lower bound.
    pub relation: ReadingRelation,
    /// Whether the row entered the fit.
    pub in_fit: bool,
    /// `(reading − offset)/R_rear`: the gain this row alone implies (a lower bound for `ge`).
    pub implied_gain: f64,
    /// The calibrated cell's reading there, N.
    pub predicted_reading_n: f64,
    /// Predicted − table reading, N.
    pub residual_n: f64,
    /// For `ge` rows: whether the prediction respects the bound; `eq` rows: always true.
    pub consistent: bool,
}

/// The load-cell calibration's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoadCellReport {
    /// The table.
    pub table: String,
    /// Fitted gain.
    pub gain: f64,
    /// Offset, N (held or fitted).
    pub offset_n: f64,
    /// Whether the offset was fitted.
    pub offset_fitted: bool,
    /// Cut-off, N (kept from the machine file).
    pub cutoff_n: f64,
    /// Every row.
    pub rows: Vec<LoadCellRow>,
    /// Rows fitted.
    pub fit_rows: usize,
    /// Smallest per-row implied gain over the fitted rows.
    pub gain_min: f64,
    /// Largest per-row implied gain over the fitted rows.
    pub gain_max: f64,
    /// Standard deviation of the per-row implied gains.
    pub gain_sd: f64,
    /// RMS reading residual over the fitted rows, N.
    pub rms_residual_n: f64,
    /// Largest reading residual over the fitted rows, N.
    pub max_residual_n: f64,
    /// Rows whose bound (`ge`) the calibration violates.
    pub inconsistent_rows: Vec<String>,
}

/// The calibrated cell and its report.
#[derive(Clone, Debug)]
pub struct LoadCellCalibration {
    /// The cell.
    pub load_cell: LoadCell,
    /// The report.
    pub report: LoadCellReport,
}

/// Rear-axle reaction on level ground, N: `W·(1 − x_G/b)`; also returns x_G.
pub fn level_rear_reaction_n(
    mass: &MassModel,
    geometry: &Geometry,
    payload_kg: f64,
    boom_angle_rad: f64,
    extension_m: f64,
) -> Result<(f64, f64), telestab_kernel::KernelError> {
    let s = mass.state(boom_angle_rad, extension_m, payload_kg)?;
    let w = s.mass_kg * GRAVITY_MPS2;
    Ok((w * (1.0 - s.cg_m.x / geometry.wheelbase_m), s.cg_m.x))
}

/// Fewest fitted rows for [`LoadCellFit::GainOnly`].
pub const MIN_LOADCELL_ROWS: usize = 1;

/// Calibrates the load cell's gain (and offset, for [`LoadCellFit::GainAndOffset`]) from a
/// table, with the rear-axle reaction from `mass` on `geometry`. The cut-off and, for
/// [`LoadCellFit::GainOnly`], the offset are kept from `current`.
pub fn calibrate_load_cell(
    table: &LoadCellTable,
    geometry: &Geometry,
    mass: &MassModel,
    current: &LoadCell,
    mode: LoadCellFit,
) -> Result<LoadCellCalibration, MachineError> {
    let err = |problem| MachineError::LoadCell {
        path: table.path.clone(),
        problem,
    };
    let mut reactions = Vec::with_capacity(table.rows.len());
    for r in &table.rows {
        let (reaction, x) = level_rear_reaction_n(
            mass,
            geometry,
            r.payload_kg,
            r.boom_angle_rad,
            r.extension_m,
        )
        .map_err(|error| {
            err(LoadCellProblem::Configuration {
                row: r.label.clone(),
                error,
            })
        })?;
        if reaction <= 0.0 {
            return Err(err(LoadCellProblem::NoRearReaction {
                row: r.label.clone(),
                reaction_n: reaction,
            }));
        }
        reactions.push((reaction, x));
    }
    let fit: Vec<(f64, f64)> = table
        .rows
        .iter()
        .zip(&reactions)
        .filter(|(r, _)| r.use_in_fit && r.relation == ReadingRelation::Eq)
        .map(|(r, (reaction, _))| (*reaction, r.reading_n))
        .collect();
    let needed = match mode {
        LoadCellFit::GainOnly => MIN_LOADCELL_ROWS,
        LoadCellFit::GainAndOffset => 2,
    };
    if fit.len() < needed {
        return Err(err(LoadCellProblem::TooFewRows {
            rows: fit.len(),
            needed,
        }));
    }
    let n = fit.len() as f64;
    let (gain, offset_n) = match mode {
        LoadCellFit::GainOnly => {
            let o = current.offset_n;
            let num: f64 = fit.iter().map(|(rr, y)| (y - o) * rr).sum();
            let den: f64 = fit.iter().map(|(rr, _)| rr * rr).sum();
            (num / den, o)
        }
        LoadCellFit::GainAndOffset => {
            let mean_r = fit.iter().map(|p| p.0).sum::<f64>() / n;
            let mean_y = fit.iter().map(|p| p.1).sum::<f64>() / n;
            let sxx: f64 = fit.iter().map(|(rr, _)| (rr - mean_r).powi(2)).sum();
            let sxy: f64 = fit.iter().map(|(rr, y)| (rr - mean_r) * (y - mean_y)).sum();
            if (sxx / n).sqrt() < 0.05 * mean_r.abs() {
                return Err(err(LoadCellProblem::OffsetNotIdentifiable));
            }
            let g = sxy / sxx;
            (g, mean_y - g * mean_r)
        }
    };
    if !(1e-4..=10.0).contains(&gain) {
        return Err(err(LoadCellProblem::GainOutOfRange { gain }));
    }
    let load_cell = LoadCell {
        gain,
        offset_n,
        cutoff_n: current.cutoff_n,
    };

    let rows: Vec<LoadCellRow> = table
        .rows
        .iter()
        .zip(&reactions)
        .map(|(r, (reaction, x))| {
            let predicted = load_cell.reading_n(*reaction);
            LoadCellRow {
                label: r.label.clone(),
                payload_kg: r.payload_kg,
                boom_angle_deg: r.boom_angle_rad.to_degrees(),
                extension_m: r.extension_m,
                cg_x_m: *x,
                rear_reaction_n: *reaction,
                reading_n: r.reading_n,
                relation: r.relation,
                in_fit: r.use_in_fit && r.relation == ReadingRelation::Eq,
                implied_gain: (r.reading_n - offset_n) / reaction,
                predicted_reading_n: predicted,
                residual_n: predicted - r.reading_n,
                consistent: r.relation == ReadingRelation::Eq || predicted >= r.reading_n,
            }
        })
        .collect();
    let fitted: Vec<&LoadCellRow> = rows.iter().filter(|r| r.in_fit).collect();
    let gains: Vec<f64> = fitted.iter().map(|r| r.implied_gain).collect();
    let mean_gain = gains.iter().sum::<f64>() / n;
    let report = LoadCellReport {
        table: table.path.display().to_string(),
        gain,
        offset_n,
        offset_fitted: mode == LoadCellFit::GainAndOffset,
        cutoff_n: current.cutoff_n,
        fit_rows: fitted.len(),
        gain_min: gains.iter().copied().fold(f64::INFINITY, f64::min),
        gain_max: gains.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        gain_sd: (gains.iter().map(|g| (g - mean_gain).powi(2)).sum::<f64>() / (n - 1.0).max(1.0))
            .sqrt(),
        rms_residual_n: (fitted.iter().map(|r| r.residual_n.powi(2)).sum::<f64>() / n).sqrt(),
        max_residual_n: fitted
            .iter()
            .map(|r| r.residual_n.abs())
            .fold(0.0, f64::max),
        inconsistent_rows: rows
            .iter()
            .filter(|r| !r.consistent)
            .map(|r| r.label.clone())
            .collect(),
        rows,
    };
    Ok(LoadCellCalibration { load_cell, report })
}

impl fmt::Display for LoadCellReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Load-cell calibration from {}: reading = gain · R_rear + offset, R_rear = W·(1 − x_G/b) on level ground",
            self.table
        )?;
        writeln!(f)?;
        writeln!(
            f,
            "  row     payload   angle    ext    x_G m   R_rear N  reading N  implied gain  predicted N  residual N  fit"
        )?;
        for r in &self.rows {
            let rel = match r.relation {
                ReadingRelation::Eq => "=",
                ReadingRelation::Ge => ">=",
            };
            writeln!(
                f,
                "  {:<7} {:>5.0} kg {:>6.1}° {:>6.3} {:>8.4} {:>10.0} {:>2}{:>8.0}  {:>11.4}  {:>11.0}  {:>+10.0}  {}",
                r.label,
                r.payload_kg,
                r.boom_angle_deg,
                r.extension_m,
                r.cg_x_m,
                r.rear_reaction_n,
                rel,
                r.reading_n,
                r.implied_gain,
                r.predicted_reading_n,
                r.residual_n,
                if r.in_fit {
                    "yes"
                } else if r.consistent {
                    "no (bound holds)"
                } else {
                    "no (BOUND VIOLATED)"
                }
            )?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "  gain {:.4} (offset {:.1} N {}, cut-off {:.0} N) from {} rows",
            self.gain,
            self.offset_n,
            if self.offset_fitted { "fitted" } else { "held" },
            self.cutoff_n,
            self.fit_rows
        )?;
        writeln!(
            f,
            "  per-row gains {:.4} … {:.4} (sd {:.4}, {:.0} % of the gain); reading residuals RMS {:.0} N, largest {:.0} N",
            self.gain_min,
            self.gain_max,
            self.gain_sd,
            100.0 * self.gain_sd / self.gain,
            self.rms_residual_n,
            self.max_residual_n
        )?;
        if self.inconsistent_rows.is_empty() {
            writeln!(
                f,
                "  every lower-bound (>=) row is consistent with the calibration"
            )
        } else {
            writeln!(
                f,
                "  lower-bound rows violated: {}",
                self.inconsistent_rows.join(", ")
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{calibrate_cg, CgTable, FitAssumptions};
    use approx::assert_relative_eq;

    fn reference_mass() -> MassModel {
        calibrate_cg(
            &CgTable::reference_table4(),
            &FitAssumptions::reference(),
            None,
        )
        .unwrap()
        .mass_model
    }

    fn reference() -> LoadCellCalibration {
        calibrate_load_cell(
            &LoadCellTable::reference_table6(),
            &Geometry::reference(),
            &reference_mass(),
            &LoadCell::default(),
            LoadCellFit::GainOnly,
        )
        .unwrap()
    }

    #[test]
    fn table6_is_read_with_filled_in_loads() {
        let t = LoadCellTable::reference_table6();
        assert_eq!(t.rows.len(), 11);
        assert_eq!(t.rows.iter().filter(|r| r.use_in_fit).count(), 7);
        assert_eq!(t.rows[5].payload_kg, 1135.0);
        assert_eq!(t.rows[5].extension_m, 0.915);
        assert_eq!(t.rows[10].relation, ReadingRelation::Ge);
    }

    /// The cut configurations put the modelled rear reaction at 4–8 kN, so the 2600 N cut-off
    /// is about half of it.
    #[test]
    fn table6_gain_and_spread() {
        let c = reference();
        let r = &c.report;
        for row in r.rows.iter().filter(|r| r.in_fit) {
            assert!((4000.0..8000.0).contains(&row.rear_reaction_n), "{row:?}");
        }
        assert_relative_eq!(c.load_cell.gain, 0.468, epsilon = 0.003);
        assert_eq!(c.load_cell.offset_n, 0.0);
        assert_eq!(c.load_cell.cutoff_n, 2600.0);
        assert_relative_eq!(r.gain_min, 0.345, epsilon = 0.003);
        assert_relative_eq!(r.gain_max, 0.634, epsilon = 0.003);
        assert!((0.08..0.12).contains(&r.gain_sd), "{}", r.gain_sd);
        // The full-extension rows never reached the cut-off: consistent with the gain.
        assert!(r.inconsistent_rows.is_empty(), "{:?}", r.inconsistent_rows);
        let text = r.to_string();
        assert!(text.contains("gain 0.46"), "{text}");
    }

    #[test]
    fn gain_and_offset_are_recovered_from_readings_over_a_range() {
        let mass = reference_mass();
        let g = Geometry::reference();
        let truth = LoadCell {
            gain: 0.52,
            offset_n: 150.0,
            cutoff_n: 2600.0,
        };
        let rows: Vec<LoadCellObservation> = [
            (0.0, -10.0, 0.0),
            (800.0, 20.0, 0.5),
            (1600.0, 40.0, 0.3),
            (0.0, 60.0, 0.0),
        ]
        .iter()
        .enumerate()
        .map(|(i, (p, a, e))| {
            let a = f64::to_radians(*a);
            let (rr, _) = level_rear_reaction_n(&mass, &g, *p, a, *e).unwrap();
            LoadCellObservation {
                label: format!("{i}"),
                payload_kg: *p,
                boom_angle_rad: a,
                extension_m: *e,
                reading_n: truth.reading_n(rr),
                relation: ReadingRelation::Eq,
                use_in_fit: true,
            }
        })
        .collect();
        let table = LoadCellTable {
            path: PathBuf::from("deadweights.csv"),
            rows,
        };
        let c = calibrate_load_cell(
            &table,
            &g,
            &mass,
            &LoadCell::default(),
            LoadCellFit::GainAndOffset,
        )
        .unwrap();
        assert_relative_eq!(c.load_cell.gain, 0.52, epsilon = 1e-9);
        assert_relative_eq!(c.load_cell.offset_n, 150.0, epsilon = 1e-6);
        assert!(c.report.max_residual_n < 1e-6);
    }

    #[test]
    fn a_cut_off_table_cannot_fit_an_offset() {
        let e = calibrate_load_cell(
            &LoadCellTable::reference_table6(),
            &Geometry::reference(),
            &reference_mass(),
            &LoadCell::default(),
            LoadCellFit::GainAndOffset,
        )
        .unwrap_err();
        // Constant readings over 4-8 kN: the regression slope is zero.
        assert!(e.to_string().contains("load-cell calibration:"), "{e}");
    }

    #[test]
    fn bad_rows_are_rejected() {
        let head = "row,payload_kg,boom_angle_deg,extension_m,reading_n,relation,use_in_fit\n";
        let e = LoadCellTable::from_csv_str(
            &format!("{head}a,0,10,1.2,2600,ge,true\n"),
            Path::new("l.csv"),
        )
        .unwrap_err();
        assert!(
            e.to_string().starts_with("l.csv:2: column `use_in_fit`"),
            "{e}"
        );
        let e = LoadCellTable::from_csv_str(
            &format!("{head}a,0,10,1.2,2600,lt,false\n"),
            Path::new("l.csv"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("`lt` is not one of eq, ge"), "{e}");
        // A configuration past the machine's range is named.
        let t = LoadCellTable::from_csv_str(
            &format!("{head}far,0,10,3.0,2600,eq,true\n"),
            Path::new("l.csv"),
        )
        .unwrap();
        let e = calibrate_load_cell(
            &t,
            &Geometry::reference(),
            &reference_mass(),
            &LoadCell::default(),
            LoadCellFit::GainOnly,
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("l.csv: load-cell calibration: row far: input boom_extension"),
            "{e}"
        );
    }
}
