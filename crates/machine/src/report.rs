//! The CG calibration and its report: the fit, residuals for every row, the identified
//! quantities with standard errors, the angle map, fit variants (how robust the numbers are to
//! the data), and what the unidentifiable assumptions do and do not change.

use std::fmt;

use serde::Serialize;
use telestab_kernel::MassModel;

use crate::assumptions::FitAssumptions;
use crate::cg_table::CgTable;
use crate::error::MachineError;
use crate::fit::{fit_cg, CgFit, CgModel, FitOptions, CG_MODEL_PARAMETERS};

/// One row of the CG table against the fitted model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RowResidual {
    /// Row label (`EP-1`, …).
    pub label: String,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Sensor boom angle, degrees.
    pub boom_angle_deg: f64,
    /// Extension, m.
    pub extension_m: f64,
    /// Measured CG, machine frame, m.
    pub measured_m: [f64; 3],
    /// Model CG, machine frame, m.
    pub fitted_m: [f64; 3],
    /// Model − measured, mm.
    pub residual_mm: [f64; 3],
    /// Length of the residual, mm.
    pub residual_norm_mm: f64,
    /// Whether the row entered the fit.
    pub in_fit: bool,
}

/// The sensor → effective boom angle map.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AngleMap {
    /// Gain (effective = gain·sensor + offset).
    pub gain: f64,
    /// Its standard error.
    pub gain_se: f64,
    /// Offset, degrees.
    pub offset_deg: f64,
    /// Its standard error, degrees.
    pub offset_se_deg: f64,
    /// `(sensor, effective)` degrees at each distinct angle of the table.
    pub at_table_angles_deg: Vec<(f64, f64)>,
}

/// The main numbers of one fit, for comparing variants.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitVariant {
    /// What differs from the main fit.
    pub name: String,
    /// Rows fitted.
    pub rows: usize,
    /// RMS over the rows of the main fit, mm.
    pub rms_main_rows_mm: f64,
    /// RMS over all rows, mm.
    pub rms_all_mm: f64,
    /// Unladen mass, kg.
    pub unladen_mass_kg: f64,
    /// Moving mass, kg.
    pub moving_mass_kg: f64,
    /// Angle gain.
    pub angle_gain: f64,
    /// Angle offset, degrees.
    pub angle_offset_deg: f64,
}

/// The effect of changing one unidentifiable assumption.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AssumptionCase {
    /// The change (`base mass 300 → 200 kg`, …); the first case is the assumption itself.
    pub change: String,
    /// Largest change of any row's model CG, mm (zero up to rounding: CG data cannot see it).
    pub max_cg_change_mm: f64,
    /// Unladen mass, kg (unchanged by construction).
    pub unladen_mass_kg: f64,
    /// Chassis mass, kg.
    pub chassis_mass_kg: f64,
    /// Chassis CG, m.
    pub chassis_cg_m: [f64; 3],
    /// Moving-mass CG along the boom at zero extension, m.
    pub moving_cg_along_m: f64,
    /// Load centre relative to the boom tip, m.
    pub load_centre_from_tip_m: [f64; 3],
    /// Roll inertia about the CG at the table's first row, kg·m².
    pub roll_inertia_kgm2: f64,
    /// Pitch inertia about the CG at the table's first row, kg·m².
    pub pitch_inertia_kgm2: f64,
}

/// The kernel mass model's values, SI (angles in rad), for reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MassModelRecord {
    /// `MassModel::chassis_mass_kg`.
    pub chassis_mass_kg: f64,
    /// `MassModel::chassis_cg_m`.
    pub chassis_cg_m: [f64; 3],
    /// `MassModel::chassis_gyration_m`.
    pub chassis_gyration_m: f64,
    /// `MassModel::max_payload_kg`.
    pub max_payload_kg: f64,
    /// `BoomModel::pivot_m`.
    pub pivot_m: [f64; 3],
    /// `BoomModel::angle_gain`.
    pub angle_gain: f64,
    /// `BoomModel::angle_offset_rad`.
    pub angle_offset_rad: f64,
    /// `BoomModel::base_mass_kg`.
    pub base_mass_kg: f64,
    /// `BoomModel::base_cg_along_m`, `base_cg_normal_m`.
    pub base_cg_m: [f64; 2],
    /// `BoomModel::moving_mass_kg`.
    pub moving_mass_kg: f64,
    /// `BoomModel::moving_cg_along_m`, `moving_cg_normal_m`.
    pub moving_cg_m: [f64; 2],
    /// `BoomModel::tip_along_m`, `tip_normal_m`.
    pub tip_m: [f64; 2],
    /// `BoomModel::load_centre_from_tip_m`.
    pub load_centre_from_tip_m: [f64; 3],
    /// `BoomModel::max_extension_m`.
    pub max_extension_m: f64,
    /// `BoomModel::min_angle_rad`.
    pub min_angle_rad: f64,
    /// `BoomModel::max_angle_rad`.
    pub max_angle_rad: f64,
}

impl From<&MassModel> for MassModelRecord {
    fn from(m: &MassModel) -> MassModelRecord {
        let b = &m.boom;
        MassModelRecord {
            chassis_mass_kg: m.chassis_mass_kg,
            chassis_cg_m: m.chassis_cg_m.coords.into(),
            chassis_gyration_m: m.chassis_gyration_m,
            max_payload_kg: m.max_payload_kg,
            pivot_m: b.pivot_m.coords.into(),
            angle_gain: b.angle_gain,
            angle_offset_rad: b.angle_offset_rad,
            base_mass_kg: b.base_mass_kg,
            base_cg_m: [b.base_cg_along_m, b.base_cg_normal_m],
            moving_mass_kg: b.moving_mass_kg,
            moving_cg_m: [b.moving_cg_along_m, b.moving_cg_normal_m],
            tip_m: [b.tip_along_m, b.tip_normal_m],
            load_centre_from_tip_m: b.load_centre_from_tip_m.into(),
            max_extension_m: b.max_extension_m,
            min_angle_rad: b.min_angle_rad,
            max_angle_rad: b.max_angle_rad,
        }
    }
}

/// Everything the CG calibration found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitReport {
    /// The CG table.
    pub table: String,
    /// Every row, fitted or not.
    pub rows: Vec<RowResidual>,
    /// Rows that entered the fit.
    pub fit_rows: usize,
    /// Parameters estimated.
    pub parameters: usize,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
    /// RMS over the fitted coordinates, mm.
    pub rms_fit_mm: f64,
    /// Largest fitted coordinate residual, mm.
    pub max_fit_mm: f64,
    /// RMS over all rows' coordinates, mm.
    pub rms_all_mm: f64,
    /// Unladen mass, kg.
    pub unladen_mass_kg: f64,
    /// Its standard error, kg.
    pub unladen_mass_se_kg: f64,
    /// Mass moving with the extension, kg.
    pub moving_mass_kg: f64,
    /// Its standard error, kg.
    pub moving_mass_se_kg: f64,
    /// The angle map.
    pub angle_map: AngleMap,
    /// The identified combinations.
    pub model: CgModel,
    /// Standard errors of the identified combinations, same order as
    /// [`crate::fit::CG_MODEL_PARAMETER_NAMES`] (0 for held parameters).
    pub model_se: Vec<f64>,
    /// The assumptions that fixed the rest.
    pub assumptions: FitAssumptions,
    /// The resulting kernel mass model.
    pub mass_model: MassModelRecord,
    /// Other fits of the same table.
    pub variants: Vec<FitVariant>,
    /// Leave-one-row-out refits, one per fitted row.
    pub leave_one_out: Vec<FitVariant>,
    /// Changes of the unidentifiable assumptions.
    pub assumption_sensitivity: Vec<AssumptionCase>,
}

/// The CG calibration: the fit, the kernel model built from it, and the report.
#[derive(Clone, Debug)]
pub struct CgCalibration {
    /// The fit.
    pub fit: CgFit,
    /// The kernel mass model (fitted combinations + assumptions).
    pub mass_model: MassModel,
    /// The report.
    pub report: FitReport,
}

fn rms_mm(residuals: &[&RowResidual]) -> f64 {
    let n = 3 * residuals.len();
    if n == 0 {
        return 0.0;
    }
    let ss: f64 = residuals
        .iter()
        .flat_map(|r| r.residual_mm)
        .map(|x| x * x)
        .sum();
    (ss / n as f64).sqrt()
}

fn residual_rows(table: &CgTable, model: &CgModel) -> Vec<RowResidual> {
    table
        .rows
        .iter()
        .map(|r| {
            let g = model.cg(r.payload_kg, r.boom_angle_rad, r.extension_m);
            let d = (g - r.cg_m) * 1e3;
            RowResidual {
                label: r.display_label(),
                payload_kg: r.payload_kg,
                boom_angle_deg: r.boom_angle_rad.to_degrees(),
                extension_m: r.extension_m,
                measured_m: r.cg_m.coords.into(),
                fitted_m: g.coords.into(),
                residual_mm: d.into(),
                residual_norm_mm: d.norm(),
                in_fit: r.use_in_fit,
            }
        })
        .collect()
}

fn variant(name: String, table: &CgTable, fit: &CgFit, main_rows: &[bool]) -> FitVariant {
    let rows = residual_rows(table, &fit.model);
    let main: Vec<&RowResidual> = rows
        .iter()
        .zip(main_rows)
        .filter(|(_, m)| **m)
        .map(|(r, _)| r)
        .collect();
    FitVariant {
        name,
        rows: fit.rows,
        rms_main_rows_mm: rms_mm(&main),
        rms_all_mm: rms_mm(&rows.iter().collect::<Vec<_>>()),
        unladen_mass_kg: fit.model.unladen_mass_kg,
        moving_mass_kg: fit.model.moving_mass_kg(),
        angle_gain: fit.model.angle_gain,
        angle_offset_deg: fit.model.angle_offset_rad.to_degrees(),
    }
}

/// Fits the CG model to `table` (rows marked `use_in_fit`), builds the kernel mass model with
/// `assumptions`, and reports residuals, uncertainty, variants and assumption sensitivity.
/// `start` (e.g. the machine file's current model) is tried as a starting point.
pub fn calibrate_cg(
    table: &CgTable,
    assumptions: &FitAssumptions,
    start: Option<&CgModel>,
) -> Result<CgCalibration, MachineError> {
    let fit = fit_cg(table, &FitOptions::default(), start)?;
    let model = fit.model;
    let fit_err = |problem| MachineError::Fit {
        path: table.path.clone(),
        problem,
    };
    let mass_model = model.to_mass_model(assumptions).map_err(fit_err)?;

    let rows = residual_rows(table, &model);
    let fitted: Vec<&RowResidual> = rows.iter().filter(|r| r.in_fit).collect();
    let max_fit_mm = fitted
        .iter()
        .flat_map(|r| r.residual_mm)
        .fold(0.0f64, |a, x| a.max(x.abs()));

    let mut angles: Vec<f64> = Vec::new();
    for r in &table.rows {
        if !angles.iter().any(|a| (a - r.boom_angle_rad).abs() < 1e-9) {
            angles.push(r.boom_angle_rad);
        }
    }
    angles.sort_by(f64::total_cmp);
    let angle_map = AngleMap {
        gain: model.angle_gain,
        gain_se: fit.standard_error(12),
        offset_deg: model.angle_offset_rad.to_degrees(),
        offset_se_deg: fit.standard_error(13).to_degrees(),
        at_table_angles_deg: angles
            .iter()
            .map(|a| (a.to_degrees(), model.effective_angle_rad(*a).to_degrees()))
            .collect(),
    };

    let main_rows: Vec<bool> = table.rows.iter().map(|r| r.use_in_fit).collect();
    let mut variants = Vec::new();
    let near = FitOptions {
        given_start_only: true,
        ..FitOptions::default()
    };
    let held = FitOptions {
        fixed_angle_gain: Some(1.0),
        ..near
    };
    if let Ok(f) = fit_cg(table, &held, Some(&model)) {
        variants.push(variant(
            "angle gain held at 1 (offset only)".into(),
            table,
            &f,
            &main_rows,
        ));
    }
    if main_rows.iter().any(|m| !m) {
        let all = FitOptions {
            all_rows: true,
            ..near
        };
        if let Ok(f) = fit_cg(table, &all, Some(&model)) {
            variants.push(variant(
                "all rows, including those marked use_in_fit = false".into(),
                table,
                &f,
                &main_rows,
            ));
        }
    }
    let mut leave_one_out = Vec::new();
    for (i, r) in table.rows.iter().enumerate().filter(|(_, r)| r.use_in_fit) {
        let mut t = table.clone();
        t.rows[i].use_in_fit = false;
        if let Ok(f) = fit_cg(&t, &near, Some(&model)) {
            leave_one_out.push(variant(
                format!("without {}", r.display_label()),
                table,
                &f,
                &main_rows,
            ));
        }
    }

    let assumption_sensitivity = assumption_cases(table, &model, assumptions);

    let model_se = (0..CG_MODEL_PARAMETERS)
        .map(|k| fit.standard_error(k))
        .collect();
    let report = FitReport {
        table: table.path.display().to_string(),
        fit_rows: fit.rows,
        parameters: CG_MODEL_PARAMETERS,
        iterations: fit.iterations,
        rms_fit_mm: rms_mm(&fitted),
        max_fit_mm,
        rms_all_mm: rms_mm(&rows.iter().collect::<Vec<_>>()),
        rows,
        unladen_mass_kg: model.unladen_mass_kg,
        unladen_mass_se_kg: fit.standard_error(0),
        moving_mass_kg: model.moving_mass_kg(),
        moving_mass_se_kg: fit.moving_mass_standard_error_kg(),
        angle_map,
        model,
        model_se,
        assumptions: *assumptions,
        mass_model: MassModelRecord::from(&mass_model),
        variants,
        leave_one_out,
        assumption_sensitivity,
    };
    Ok(CgCalibration {
        fit,
        mass_model,
        report,
    })
}

fn assumption_cases(table: &CgTable, model: &CgModel, a: &FitAssumptions) -> Vec<AssumptionCase> {
    let mut cases = vec![("as assumed".to_string(), *a)];
    let mut push = |name: String, f: &dyn Fn(&mut FitAssumptions)| {
        let mut b = *a;
        f(&mut b);
        cases.push((name, b));
    };
    for d in [-100.0, 100.0] {
        push(
            format!(
                "base mass {:.0} -> {:.0} kg",
                a.base_mass_kg,
                a.base_mass_kg + d
            ),
            &|b| b.base_mass_kg += d,
        );
    }
    for d in [-0.5, 0.5] {
        push(
            format!(
                "base CG along {:.2} -> {:.2} m",
                a.base_cg_along_m,
                a.base_cg_along_m + d
            ),
            &|b| b.base_cg_along_m += d,
        );
    }
    for (axis, k) in [("x", 0), ("z", 2)] {
        for d in [-0.2, 0.2] {
            push(
                format!(
                    "boom pivot {axis} {:.2} -> {:.2} m",
                    a.pivot_m[k],
                    a.pivot_m[k] + d
                ),
                &|b| b.pivot_m[k] += d,
            );
        }
    }
    let Some(first) = table.rows.first() else {
        return Vec::new();
    };
    let baseline = model.to_mass_model(a).ok();
    cases
        .into_iter()
        .filter_map(|(change, b)| {
            let m = model.to_mass_model(&b).ok()?;
            let mut max_change: f64 = 0.0;
            for r in &table.rows {
                let s = m
                    .state(r.boom_angle_rad, r.extension_m, r.payload_kg)
                    .ok()?;
                if let Some(base) = &baseline {
                    let s0 = base
                        .state(r.boom_angle_rad, r.extension_m, r.payload_kg)
                        .ok()?;
                    max_change = max_change.max((s.cg_m - s0.cg_m).norm() * 1e3);
                }
            }
            let s = m
                .state(first.boom_angle_rad, first.extension_m, first.payload_kg)
                .ok()?;
            Some(AssumptionCase {
                change,
                max_cg_change_mm: max_change,
                unladen_mass_kg: m.unladen_mass_kg(),
                chassis_mass_kg: m.chassis_mass_kg,
                chassis_cg_m: m.chassis_cg_m.coords.into(),
                moving_cg_along_m: m.boom.moving_cg_along_m,
                load_centre_from_tip_m: m.boom.load_centre_from_tip_m.into(),
                roll_inertia_kgm2: s.inertia_kgm2[(0, 0)],
                pitch_inertia_kgm2: s.inertia_kgm2[(1, 1)],
            })
        })
        .collect()
}

fn xyz(v: &[f64; 3], digits: usize) -> String {
    format!(
        "({:.*}, {:.*}, {:.*})",
        digits, v[0], digits, v[1], digits, v[2]
    )
}

impl fmt::Display for FitReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "CG-model fit of {}: {} of {} rows, {} parameters, Levenberg-Marquardt ({} iterations)",
            self.table,
            self.fit_rows,
            self.rows.len(),
            self.parameters,
            self.iterations
        )?;
        writeln!(f)?;
        writeln!(
            f,
            "  row      payload   angle    ext   measured x, y, z (m)          residual x, y, z (mm)     |r| mm  fit"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "  {:<7} {:>5.0} kg {:>6.1}° {:>6.3}  {:>7.4} {:>8.4} {:>7.4}    {:>+7.1} {:>+7.1} {:>+7.1}   {:>7.1}  {}",
                r.label,
                r.payload_kg,
                r.boom_angle_deg,
                r.extension_m,
                r.measured_m[0],
                r.measured_m[1],
                r.measured_m[2],
                r.residual_mm[0],
                r.residual_mm[1],
                r.residual_mm[2],
                r.residual_norm_mm,
                if r.in_fit { "yes" } else { "no" }
            )?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "  RMS {:.2} mm over the {} fitted coordinates (largest {:.1} mm); {:.1} mm over all {}",
            self.rms_fit_mm,
            3 * self.fit_rows,
            self.max_fit_mm,
            self.rms_all_mm,
            3 * self.rows.len()
        )?;
        writeln!(f)?;
        writeln!(f, "Identified")?;
        writeln!(
            f,
            "  unladen mass     {:.0} ± {:.0} kg",
            self.unladen_mass_kg, self.unladen_mass_se_kg
        )?;
        writeln!(
            f,
            "  moving mass      {:.0} ± {:.0} kg (moves 1:1 with the extension)",
            self.moving_mass_kg, self.moving_mass_se_kg
        )?;
        let a = &self.angle_map;
        writeln!(
            f,
            "  angle map        effective = {:.4} (± {:.4}) · sensor {:+.3}° (± {:.3}°)",
            a.gain, a.gain_se, a.offset_deg, a.offset_se_deg
        )?;
        let pairs: Vec<String> = a
            .at_table_angles_deg
            .iter()
            .map(|(s, e)| format!("{s:.1}° -> {e:.2}°"))
            .collect();
        writeln!(f, "                   {}", pairs.join(", "))?;
        let m = &self.model;
        writeln!(
            f,
            "  payload path     Q {} m, reach L {:.4} m, normal h {:.4} m (payload {:.1} mm {} of the centre line)",
            xyz(&m.payload_origin_m, 4),
            m.payload_along_m,
            m.payload_normal_m,
            m.payload_origin_m[1].abs() * 1e3,
            if m.payload_origin_m[1] < 0.0 { "right" } else { "left" }
        )?;
        writeln!(
            f,
            "  unladen moments  c {} m, s_u {:.4} m, s_n {:.4} m",
            xyz(&m.static_cg_m, 4),
            m.boom_moment_along_m,
            m.boom_moment_normal_m
        )?;
        writeln!(f)?;
        writeln!(f, "Sensitivity to the data")?;
        writeln!(
            f,
            "  {:<52} {:>4} {:>9} {:>8} {:>7} {:>7} {:>8} {:>8}",
            "variant", "rows", "RMS fit", "RMS all", "M kg", "m_m kg", "gain", "offset°"
        )?;
        let line = |f: &mut fmt::Formatter<'_>, v: &FitVariant| {
            writeln!(
                f,
                "  {:<52} {:>4} {:>9.2} {:>8.1} {:>7.0} {:>7.0} {:>8.4} {:>8.3}",
                v.name,
                v.rows,
                v.rms_main_rows_mm,
                v.rms_all_mm,
                v.unladen_mass_kg,
                v.moving_mass_kg,
                v.angle_gain,
                v.angle_offset_deg
            )
        };
        line(
            f,
            &FitVariant {
                name: "main fit".into(),
                rows: self.fit_rows,
                rms_main_rows_mm: self.rms_fit_mm,
                rms_all_mm: self.rms_all_mm,
                unladen_mass_kg: self.unladen_mass_kg,
                moving_mass_kg: self.moving_mass_kg,
                angle_gain: self.angle_map.gain,
                angle_offset_deg: self.angle_map.offset_deg,
            },
        )?;
        for v in self.variants.iter().chain(&self.leave_one_out) {
            line(f, v)?;
        }
        if !self.leave_one_out.is_empty() {
            let (lo, hi) = self
                .leave_one_out
                .iter()
                .map(|v| v.unladen_mass_kg)
                .fold((f64::MAX, f64::MIN), |(lo, hi), x| (lo.min(x), hi.max(x)));
            writeln!(f, "  leave-one-out unladen mass: {lo:.0} … {hi:.0} kg")?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "Sensitivity to the assumptions (CG data cannot see them: every model CG and the unladen mass stay put)"
        )?;
        writeln!(
            f,
            "  {:<34} {:>8} {:>7} {:>8} {:>26} {:>9} {:>26} {:>8} {:>8}",
            "change",
            "ΔCG mm",
            "M kg",
            "m_c kg",
            "chassis CG m",
            "a_m m",
            "load centre from tip m",
            "Ixx",
            "Iyy"
        )?;
        for c in &self.assumption_sensitivity {
            writeln!(
                f,
                "  {:<34} {:>8.1e} {:>7.0} {:>8.0} {:>26} {:>9.3} {:>26} {:>8.0} {:>8.0}",
                c.change,
                c.max_cg_change_mm,
                c.unladen_mass_kg,
                c.chassis_mass_kg,
                xyz(&c.chassis_cg_m, 3),
                c.moving_cg_along_m,
                xyz(&c.load_centre_from_tip_m, 3),
                c.roll_inertia_kgm2,
                c.pitch_inertia_kgm2
            )?;
        }
        if let Some(first) = self.rows.first() {
            writeln!(
                f,
                "  (Ixx, Iyy: kg·m² about the CG at {}; ΔCG: largest change of any row's model CG)",
                first.label
            )?;
        }
        writeln!(f)?;
        let s = &self.assumptions;
        writeln!(f, "Assumptions (not identifiable from CG data)")?;
        writeln!(
            f,
            "  boom pivot {} m; base section {:.0} kg at ({:.3}, {:.3}) m along/normal; chassis gyration {:.2} m",
            xyz(&s.pivot_m, 3),
            s.base_mass_kg,
            s.base_cg_along_m,
            s.base_cg_normal_m,
            s.chassis_gyration_m
        )?;
        writeln!(f)?;
        let r = &self.mass_model;
        writeln!(f, "Mass model")?;
        writeln!(
            f,
            "  chassis {:.1} kg at {} m; base {:.1} kg; moving {:.1} kg at ({:.4}, {:.4}) m along/normal",
            r.chassis_mass_kg,
            xyz(&r.chassis_cg_m, 4),
            r.base_mass_kg,
            r.moving_mass_kg,
            r.moving_cg_m[0],
            r.moving_cg_m[1]
        )?;
        writeln!(
            f,
            "  tip ({:.4}, {:.4}) m along/normal; load centre from tip {} m",
            r.tip_m[0],
            r.tip_m[1],
            xyz(&r.load_centre_from_tip_m, 4)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn reference() -> CgCalibration {
        calibrate_cg(
            &CgTable::reference_table4(),
            &FitAssumptions::reference(),
            None,
        )
        .unwrap()
    }

    /// Per-EP residuals (mm) as the report quotes them, to ±0.15 mm.
    #[test]
    fn table4_residuals_per_ep() {
        let r = reference().report;
        let expect: [[f64; 3]; 12] = [
            [2.4, 3.6, -0.2],
            [-3.1, 4.4, 0.6],
            [2.2, 1.3, -1.1],
            [-2.2, 1.5, 1.1],
            [-0.9, -0.4, -2.6],
            [2.4, -1.1, 2.4],
            [-2.5, -1.1, -0.3],
            [2.5, -1.7, 0.3],
            [-0.8, -6.6, -0.2],
            [44.4, -9.7, -69.0],
            [40.1, -6.0, -219.8],
            [23.6, -7.6, -398.4],
        ];
        for (row, e) in r.rows.iter().zip(expect) {
            for (got, want) in row.residual_mm.iter().zip(e) {
                assert_relative_eq!(*got, want, epsilon = 0.15);
            }
        }
        assert_relative_eq!(r.rms_fit_mm, 2.32, epsilon = 0.01);
        assert_relative_eq!(r.max_fit_mm, 6.6, epsilon = 0.1);
        assert_relative_eq!(r.rms_all_mm, 77.5, epsilon = 0.2);
        assert_relative_eq!(r.unladen_mass_kg, 2700.0, epsilon = 1.0);
        assert_relative_eq!(r.moving_mass_kg, 454.0, epsilon = 1.0);
        assert!((40.0..48.0).contains(&r.unladen_mass_se_kg));
    }

    #[test]
    fn variants_bracket_the_mass_and_the_full_table_is_much_worse() {
        let r = reference().report;
        let held = &r.variants[0];
        assert_eq!(held.angle_gain, 1.0);
        assert!(held.rms_main_rows_mm > 7.0);
        let all = &r.variants[1];
        assert_eq!(all.rows, 12);
        assert!(all.rms_all_mm > 30.0, "{}", all.rms_all_mm);
        assert!(all.unladen_mass_kg < 2400.0);
        assert_eq!(r.leave_one_out.len(), 9);
        for v in &r.leave_one_out {
            assert!((2600.0..2800.0).contains(&v.unladen_mass_kg), "{v:?}");
            // Over the nine main rows, the left-out one included.
            assert!(v.rms_main_rows_mm < 3.2, "{v:?}");
        }
    }

    #[test]
    fn assumptions_move_the_split_never_the_cgs_or_the_mass() {
        let r = reference().report;
        assert_eq!(r.assumption_sensitivity.len(), 9);
        let base = &r.assumption_sensitivity[0];
        for c in &r.assumption_sensitivity {
            assert!(c.max_cg_change_mm < 1e-9, "{c:?}");
            assert_relative_eq!(c.unladen_mass_kg, base.unladen_mass_kg, epsilon = 1e-9);
        }
        // +100 kg of base section comes out of the chassis one for one.
        let more = &r.assumption_sensitivity[2];
        assert_relative_eq!(
            more.chassis_mass_kg,
            base.chassis_mass_kg - 100.0,
            epsilon = 1e-9
        );
        // The inertia does change: that is what the assumptions are for.
        assert!((more.pitch_inertia_kgm2 - base.pitch_inertia_kgm2).abs() > 1.0);
    }

    #[test]
    fn report_displays_every_row_and_the_headline_numbers() {
        let text = reference().report.to_string();
        for ep in 1..=12 {
            assert!(
                text.contains(&format!("EP-{ep} ")),
                "EP-{ep} missing:\n{text}"
            );
        }
        assert!(text.contains("unladen mass     2700 ± "), "{text}");
        assert!(text.contains("-10.0° -> -16.54°"), "{text}");
        assert!(
            text.contains("RMS 2.32 mm over the 27 fitted coordinates"),
            "{text}"
        );
    }

    #[test]
    fn report_serialises_to_json() {
        let v = serde_json::to_value(&reference().report).unwrap();
        assert_eq!(v["rows"].as_array().unwrap().len(), 12);
        assert!(v["unladen_mass_kg"].as_f64().unwrap() > 2600.0);
        assert_eq!(v["rows"][9]["in_fit"], false);
    }
}
