//! `telestab calibrate` without the I/O: refit a machine file's mass model from a CG table
//! (and its load-cell gain from a load-cell table), report, and produce the new file's text.
//!
//! The fit's unidentifiable assumptions come from the machine file's `[mass]`/`[boom]` when it
//! has them (a refit keeps the integrator's pivot, base section and gyration), else from
//! [`FitAssumptions::reference_for_table`].

use std::fmt;
use std::path::Path;

use serde::Serialize;
use telestab_kernel::{LoadCell, MassModel};

use crate::assumptions::FitAssumptions;
use crate::cg_table::CgTable;
use crate::error::MachineError;
use crate::file::MachineFile;
use crate::fit::CgModel;
use crate::loadcell::{calibrate_load_cell, LoadCellFit, LoadCellReport, LoadCellTable};
use crate::report::{calibrate_cg, FitReport};
use crate::writer::{updated_machine_toml, Provenance};

/// Where the fit's assumptions came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AssumptionSource {
    /// The input machine file's `[mass]` and `[boom]`.
    MachineFile,
    /// The reference defaults (the input had no mass model).
    ReferenceDefaults,
}

/// What a calibration reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CalibrationReport {
    /// The machine file that was refitted.
    pub machine: String,
    /// Where the assumptions came from.
    pub assumptions_from: AssumptionSource,
    /// The CG fit.
    pub fit: FitReport,
    /// The load-cell calibration, when a table was given.
    pub load_cell: Option<LoadCellReport>,
    /// The load-cell gain kept from the input when no table was given.
    pub load_cell_gain_kept: Option<f64>,
}

/// A finished calibration.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The report.
    pub report: CalibrationReport,
    /// The fitted mass model (unrounded).
    pub mass_model: MassModel,
    /// The load cell (calibrated, or kept from the input).
    pub load_cell: LoadCell,
    /// The calibrated machine file's text: the input with `[mass]`, `[boom]` and
    /// `[load_cell]` updated, everything else verbatim.
    pub toml: String,
    /// That text, parsed and validated.
    pub machine: MachineFile,
}

/// `EP-1..9` for consecutive numeric labels, the labels themselves for a few, else a count.
fn label_summary(labels: &[String]) -> String {
    let numbers: Option<Vec<u32>> = labels.iter().map(|l| l.parse().ok()).collect();
    if let Some(n) = numbers {
        if n.len() > 1 && n.windows(2).all(|w| w[1] == w[0] + 1) {
            return format!("EP-{}..{}", n[0], n[n.len() - 1]);
        }
    }
    if labels.len() <= 6 {
        labels.join(", ")
    } else {
        format!("{} rows", labels.len())
    }
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Refits the machine file `machine_text` (from `machine_path`) to `cg_table`, and its load
/// cell to `load_cell_table` when given.
pub fn calibrate(
    machine_text: &str,
    machine_path: &Path,
    cg_table: &CgTable,
    load_cell_table: Option<&LoadCellTable>,
    load_cell_fit: LoadCellFit,
) -> Result<Calibration, MachineError> {
    let input = MachineFile::from_toml_str(machine_text, machine_path)?;
    let (assumptions, start, source) = match &input.mass {
        Some(m) => (
            FitAssumptions::from_mass_model(m),
            Some(CgModel::from_mass_model(m)),
            AssumptionSource::MachineFile,
        ),
        None => (
            FitAssumptions::reference_for_table(cg_table),
            None,
            AssumptionSource::ReferenceDefaults,
        ),
    };
    let cg = calibrate_cg(cg_table, &assumptions, start.as_ref())?;
    let lc = load_cell_table
        .map(|t| {
            calibrate_load_cell(
                t,
                &input.geometry,
                &cg.mass_model,
                &input.load_cell,
                load_cell_fit,
            )
        })
        .transpose()?;

    let labels: Vec<String> = cg_table.fit_rows().map(|r| r.label.clone()).collect();
    let provenance = Provenance {
        cg: format!(
            "{} {} LM fit (telestab calibrate)",
            file_name(&cg_table.path),
            label_summary(&labels)
        ),
        load_cell: load_cell_table.map(|t| {
            format!(
                "{} {} rows, level-ground rear reaction from the fitted CG",
                file_name(&t.path),
                lc.as_ref().map_or(0, |c| c.report.fit_rows)
            )
        }),
    };
    let load_cell = lc.as_ref().map_or(input.load_cell, |c| c.load_cell);
    let toml = updated_machine_toml(
        machine_text,
        machine_path,
        &cg.mass_model,
        lc.as_ref().map(|c| &c.load_cell),
        &provenance,
    )?;
    let machine = MachineFile::from_toml_str(&toml, machine_path)?;
    Ok(Calibration {
        report: CalibrationReport {
            machine: machine_path.display().to_string(),
            assumptions_from: source,
            fit: cg.report,
            load_cell_gain_kept: lc.is_none().then_some(input.load_cell.gain),
            load_cell: lc.map(|c| c.report),
        },
        mass_model: cg.mass_model,
        load_cell,
        toml,
        machine,
    })
}

impl fmt::Display for CalibrationReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Calibrating {} (assumptions from {})",
            self.machine,
            match self.assumptions_from {
                AssumptionSource::MachineFile => "its [mass] and [boom]",
                AssumptionSource::ReferenceDefaults =>
                    "the reference defaults: it has no mass model",
            }
        )?;
        writeln!(f)?;
        write!(f, "{}", self.fit)?;
        writeln!(f)?;
        match (&self.load_cell, self.load_cell_gain_kept) {
            (Some(lc), _) => write!(f, "{lc}"),
            (None, Some(gain)) => writeln!(
                f,
                "Load cell: gain {gain} kept from the machine file (no load-cell table); it was calibrated against the previous mass model"
            ),
            (None, None) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::file::REFERENCE_TOML;
    use approx::assert_relative_eq;

    const GEOMETRY_ONLY: &str = "[geometry]\nwheelbase_m = 1.75\ntrack_m = 1.256\npivot_height_m = 0.544\naxle_stop_deg = 7.0\n\n[sim]\nseed = 7\n";

    #[test]
    fn labels_are_summarised() {
        let l = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(label_summary(&l(&["1", "2", "3"])), "EP-1..3");
        assert_eq!(label_summary(&l(&["1", "3"])), "1, 3");
        assert_eq!(
            label_summary(&l(&["a", "b", "c", "d", "e", "f", "g"])),
            "7 rows"
        );
    }

    #[test]
    fn geometry_only_file_is_calibrated_with_reference_assumptions() {
        let c = calibrate(
            GEOMETRY_ONLY,
            Path::new("m.toml"),
            &CgTable::reference_table4(),
            Some(&LoadCellTable::reference_table6()),
            LoadCellFit::GainOnly,
        )
        .unwrap();
        assert_eq!(
            c.report.assumptions_from,
            AssumptionSource::ReferenceDefaults
        );
        assert!(c.toml.starts_with(GEOMETRY_ONLY));
        assert!(c
            .toml
            .contains("# fitted: reference-table4.csv EP-1..9 LM fit (telestab calibrate)"));
        let m = c.machine.mass.unwrap();
        assert_relative_eq!(m.unladen_mass_kg(), 2700.0, epsilon = 1.0);
        assert_relative_eq!(c.machine.load_cell.gain, 0.468, epsilon = 0.003);
        let text = c.report.to_string();
        assert!(
            text.contains("assumptions from the reference defaults"),
            "{text}"
        );
        assert!(text.contains("Load-cell calibration from"), "{text}");
    }

    /// Refitting the reference file to the table it was fitted to changes nothing but the
    /// comments: the written values are stable under their own rounding.
    #[test]
    fn refitting_the_reference_reproduces_its_values() {
        let c = calibrate(
            REFERENCE_TOML,
            Path::new("machines/reference.toml"),
            &CgTable::reference_table4(),
            Some(&LoadCellTable::reference_table6()),
            LoadCellFit::GainOnly,
        )
        .unwrap();
        assert_eq!(c.report.assumptions_from, AssumptionSource::MachineFile);
        let reference = MachineFile::reference();
        assert_eq!(c.machine.mass, reference.mass);
        assert_eq!(c.machine.load_cell, reference.load_cell);
        assert_eq!(c.machine.geometry, reference.geometry);
        assert_eq!(c.machine.tyres, reference.tyres);
    }

    #[test]
    fn without_a_load_cell_table_the_gain_is_kept_and_said_so() {
        let c = calibrate(
            REFERENCE_TOML,
            Path::new("machines/reference.toml"),
            &CgTable::reference_table4(),
            None,
            LoadCellFit::GainOnly,
        )
        .unwrap();
        assert_eq!(c.load_cell, MachineFile::reference().load_cell);
        assert!(c.report.to_string().contains("kept from the machine file"));
    }
}
