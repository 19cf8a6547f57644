//! Writing a calibrated machine file: the input file's text with the fitted `[mass]`, `[boom]`
//! and `[load_cell]` values replaced in place (through `toml_edit`, so every other table, key,
//! comment and blank line of the input stays verbatim).
//!
//! Each key is one of:
//! - *fitted*: overwritten, with a trailing `# fitted: <note>` comment;
//! - *assumed*: the fit's assumptions (boom pivot, base section, chassis gyration) and the
//!   machine's range; kept as written when the input has them (the fit used those values),
//!   added with `# assumed: telestab reference default` otherwise.
//!
//! Values are rounded to what a machine file needs: masses to 0.1 kg, lengths to 0.1 mm, the
//! angle gain to 1e-5, angles to 1e-4°, the load-cell gain to 1e-5.

use std::path::Path;

use telestab_kernel::{LoadCell, MassModel};
use toml_edit::{Array, DocumentMut, Item, Table, Value};

use crate::error::MachineError;

/// Where the fitted values came from, for the comments.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Provenance {
    /// Note on the mass-model values, e.g. `Table 4 EP-1..9 LM fit`.
    pub cg: String,
    /// Note on the load-cell gain (`None`: the load cell was not recalibrated).
    pub load_cell: Option<String>,
}

fn round(x: f64, decimals: i32) -> f64 {
    let s = 10f64.powi(decimals);
    let r = (x * s).round() / s;
    if r == 0.0 {
        0.0 // no "-0.0" in files
    } else {
        r
    }
}

#[derive(Clone, Copy)]
enum Kind {
    Fitted,
    Assumed,
}

struct Entry {
    table: &'static str,
    key: &'static str,
    value: Value,
    kind: Kind,
}

fn num(x: f64, decimals: i32) -> Value {
    Value::from(round(x, decimals))
}

fn arr(xs: &[f64], decimals: i32) -> Value {
    Value::Array(xs.iter().map(|x| round(*x, decimals)).collect::<Array>())
}

fn mass_entries(m: &MassModel) -> Vec<Entry> {
    let b = &m.boom;
    let e = |table, key, value, kind| Entry {
        table,
        key,
        value,
        kind,
    };
    use Kind::{Assumed, Fitted};
    vec![
        e("mass", "chassis_mass_kg", num(m.chassis_mass_kg, 1), Fitted),
        e(
            "mass",
            "chassis_cg_m",
            arr(&m.chassis_cg_m.coords.as_slice()[..3], 4),
            Fitted,
        ),
        e(
            "mass",
            "chassis_gyration_m",
            num(m.chassis_gyration_m, 4),
            Assumed,
        ),
        e("mass", "max_payload_kg", num(m.max_payload_kg, 1), Assumed),
        e(
            "boom",
            "pivot_m",
            arr(b.pivot_m.coords.as_slice(), 4),
            Assumed,
        ),
        e("boom", "angle_gain", num(b.angle_gain, 5), Fitted),
        e(
            "boom",
            "angle_offset_deg",
            num(b.angle_offset_rad.to_degrees(), 4),
            Fitted,
        ),
        e("boom", "base_mass_kg", num(b.base_mass_kg, 1), Assumed),
        e(
            "boom",
            "base_cg_m",
            arr(&[b.base_cg_along_m, b.base_cg_normal_m], 4),
            Assumed,
        ),
        e("boom", "moving_mass_kg", num(b.moving_mass_kg, 1), Fitted),
        e(
            "boom",
            "moving_cg_m",
            arr(&[b.moving_cg_along_m, b.moving_cg_normal_m], 4),
            Fitted,
        ),
        e(
            "boom",
            "tip_m",
            arr(&[b.tip_along_m, b.tip_normal_m], 4),
            Fitted,
        ),
        e(
            "boom",
            "load_centre_from_tip_m",
            arr(b.load_centre_from_tip_m.as_slice(), 4),
            Fitted,
        ),
        e(
            "boom",
            "max_extension_m",
            num(b.max_extension_m, 4),
            Assumed,
        ),
        e(
            "boom",
            "min_angle_deg",
            num(b.min_angle_rad.to_degrees(), 4),
            Assumed,
        ),
        e(
            "boom",
            "max_angle_deg",
            num(b.max_angle_rad.to_degrees(), 4),
            Assumed,
        ),
    ]
}

fn table_mut<'a>(
    doc: &'a mut DocumentMut,
    name: &'static str,
    path: &Path,
) -> Result<&'a mut Table, MachineError> {
    let item = doc.entry(name).or_insert_with(|| {
        let mut t = Table::new();
        t.decor_mut().set_prefix("\n");
        Item::Table(t)
    });
    item.as_table_mut().ok_or_else(|| MachineError::Syntax {
        path: path.to_path_buf(),
        line: None,
        message: format!("[{name}] is not a plain table; cannot update it in place"),
    })
}

/// Sets `key` to `value` with a trailing `comment`, keeping the key's position and any comment
/// lines above it.
fn set(table: &mut Table, key: &str, mut value: Value, comment: &str) {
    let suffix = format!("  # {comment}");
    match table.get_mut(key) {
        Some(Item::Value(old)) => {
            let prefix = old
                .decor()
                .prefix()
                .and_then(|p| p.as_str())
                .unwrap_or(" ")
                .to_string();
            value.decor_mut().set_prefix(prefix);
            value.decor_mut().set_suffix(suffix);
            *table.get_mut(key).expect("present") = Item::Value(value);
        }
        _ => {
            value.decor_mut().set_prefix(" ");
            value.decor_mut().set_suffix(suffix);
            table.insert(key, Item::Value(value));
        }
    }
}

/// The machine file `original` with the mass model `mass` and (when recalibrated)
/// `load_cell` written in. `path` is used in messages.
pub fn updated_machine_toml(
    original: &str,
    path: &Path,
    mass: &MassModel,
    load_cell: Option<&LoadCell>,
    provenance: &Provenance,
) -> Result<String, MachineError> {
    let mut doc: DocumentMut =
        original
            .parse()
            .map_err(|e: toml_edit::TomlError| MachineError::Syntax {
                path: path.to_path_buf(),
                line: None,
                message: e.message().to_string(),
            })?;
    let fitted = format!("fitted: {}", provenance.cg);
    for entry in mass_entries(mass) {
        let table = table_mut(&mut doc, entry.table, path)?;
        match entry.kind {
            Kind::Fitted => set(table, entry.key, entry.value, &fitted),
            Kind::Assumed if !table.contains_key(entry.key) => set(
                table,
                entry.key,
                entry.value,
                "assumed: telestab reference default",
            ),
            Kind::Assumed => {}
        }
    }
    if let (Some(cell), Some(note)) = (load_cell, &provenance.load_cell) {
        let table = table_mut(&mut doc, "load_cell", path)?;
        set(table, "gain", num(cell.gain, 5), &format!("fitted: {note}"));
        for (key, v) in [("offset_n", cell.offset_n), ("cutoff_n", cell.cutoff_n)] {
            if !table.contains_key(key) {
                set(table, key, num(v, 1), "assumed: kernel default");
            }
        }
    }
    Ok(doc.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MachineFile;
    use nalgebra::{Point3, Vector3};
    use telestab_kernel::BoomModel;

    fn model() -> MassModel {
        MassModel {
            chassis_mass_kg: 1946.05261,
            chassis_cg_m: Point3::new(0.626_44, -0.080_63, 0.646_94),
            chassis_gyration_m: 0.9,
            boom: BoomModel {
                pivot_m: Point3::new(-0.15, 0.0, 1.4),
                angle_gain: 1.170_845_3,
                angle_offset_rad: (-4.835_736f64).to_radians(),
                base_mass_kg: 300.0,
                base_cg_along_m: 1.1,
                base_cg_normal_m: 0.0,
                moving_mass_kg: 454.006_66,
                moving_cg_along_m: 1.563_2,
                moving_cg_normal_m: -0.274_2,
                tip_along_m: 2.137_1,
                tip_normal_m: -0.360_2,
                load_centre_from_tip_m: Vector3::new(0.792, -0.0955, 0.2065),
                max_extension_m: 1.24,
                min_angle_rad: (-10f64).to_radians(),
                max_angle_rad: 62f64.to_radians(),
            },
            max_payload_kg: 1600.0,
        }
    }

    const INPUT: &str = r#"# my machine
[machine]
name = "m"

[geometry]
wheelbase_m = 1.75  # given
track_m = 1.256
pivot_height_m = 0.544
axle_stop_deg = 7.0

[monitor]
# belongs to someone else
rate_hz = 100
"#;

    fn provenance() -> Provenance {
        Provenance {
            cg: "cg.csv 9 rows LM fit".into(),
            load_cell: Some("lc.csv 7 rows".into()),
        }
    }

    #[test]
    fn geometry_only_input_gains_complete_tables_and_keeps_the_rest_verbatim() {
        let cell = LoadCell {
            gain: 0.468_04,
            offset_n: 0.0,
            cutoff_n: 2600.0,
        };
        let out = updated_machine_toml(
            INPUT,
            Path::new("m.toml"),
            &model(),
            Some(&cell),
            &provenance(),
        )
        .unwrap();
        assert!(out.starts_with(INPUT), "{out}");
        assert!(
            out.contains("chassis_mass_kg = 1946.1  # fitted: cg.csv 9 rows LM fit\n"),
            "{out}"
        );
        assert!(
            out.contains("angle_offset_deg = -4.8357  # fitted"),
            "{out}"
        );
        assert!(
            out.contains("pivot_m = [-0.15, 0.0, 1.4]  # assumed: telestab reference default"),
            "{out}"
        );
        assert!(
            out.contains("gain = 0.46804  # fitted: lc.csv 7 rows"),
            "{out}"
        );
        assert!(
            out.contains("cutoff_n = 2600.0  # assumed: kernel default"),
            "{out}"
        );
        let f = MachineFile::from_toml_str(&out, Path::new("m.toml")).unwrap();
        let m = f.mass.unwrap();
        assert_eq!(m.chassis_mass_kg, 1946.1);
        assert_eq!(m.boom.tip_normal_m, -0.3602);
        assert_eq!(f.load_cell.gain, 0.46804);
    }

    #[test]
    fn existing_values_are_replaced_in_place_and_assumptions_kept() {
        let first = updated_machine_toml(INPUT, Path::new("m.toml"), &model(), None, &provenance())
            .unwrap();
        // Hand-edit an assumption and add a comment above a fitted key.
        let edited = first
            .replace(
                "base_mass_kg = 300.0  # assumed: telestab reference default",
                "base_mass_kg = 250  # mine",
            )
            .replace(
                "moving_mass_kg =",
                "# measured on a scale, once\nmoving_mass_kg =",
            );
        let mut m = model();
        m.boom.moving_mass_kg = 460.0;
        let second =
            updated_machine_toml(&edited, Path::new("m.toml"), &m, None, &provenance()).unwrap();
        assert!(second.contains("base_mass_kg = 250  # mine\n"), "{second}");
        assert!(
            second.contains("# measured on a scale, once\nmoving_mass_kg = 460.0  # fitted"),
            "{second}"
        );
        assert_eq!(second.matches("moving_mass_kg").count(), 1);
        assert!(
            !second.contains("[load_cell]"),
            "no load-cell table without a calibration"
        );
    }

    #[test]
    fn rounding_never_writes_negative_zero() {
        assert_eq!(round(-1e-9, 4).to_string(), "0");
        assert_eq!(round(0.626_44, 4), 0.6264);
    }
}

#[cfg(test)]
mod proptests {
    use super::*;
    use crate::{calibrate_cg, CgTable, FitAssumptions, MachineFile};
    use proptest::prelude::*;

    const GEOMETRY: &str =
        "[geometry]\nwheelbase_m = 1.75\ntrack_m = 1.256\npivot_height_m = 0.544\naxle_stop_deg = 7.0\n";

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The rounding of a written file moves no CG by more than 0.1 mm.
        #[test]
        fn written_file_reproduces_the_unrounded_model(
            angle_deg in -10.0..62.0f64,
            extension in 0.0..1.24f64,
            payload in 0.0..1600.0f64,
        ) {
            let fitted = reference_fit();
            let text = updated_machine_toml(
                GEOMETRY,
                Path::new("m.toml"),
                &fitted,
                None,
                &Provenance { cg: "t".into(), load_cell: None },
            )
            .unwrap();
            let written = MachineFile::from_toml_str(&text, Path::new("m.toml")).unwrap().mass.unwrap();
            let th = angle_deg.to_radians();
            let a = fitted.state(th, extension, payload).unwrap();
            let b = written.state(th, extension, payload).unwrap();
            prop_assert!((a.cg_m - b.cg_m).norm() < 1e-4, "{} mm", (a.cg_m - b.cg_m).norm() * 1e3);
        }
    }

    fn reference_fit() -> MassModel {
        use std::sync::OnceLock;
        static FIT: OnceLock<MassModel> = OnceLock::new();
        *FIT.get_or_init(|| {
            calibrate_cg(
                &CgTable::reference_table4(),
                &FitAssumptions::reference(),
                None,
            )
            .unwrap()
            .mass_model
        })
    }
}
