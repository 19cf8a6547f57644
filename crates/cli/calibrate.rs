//! `telestab calibrate`: refit a machine file's mass model (and load-cell gain) from an
//! integrator's own measurements. The logic lives in `telestab_machine::calibrate`; this is
//! the argument parsing and the I/O.
//!
//! ```text
//! telestab calibrate --machine machines/reference.toml --cg-table machines/reference-table4.csv \
//!     --loadcell-table machines/reference-table6-loadcell.csv --write OUT.toml
//! ```
//!
//! `--write` writes the input file with `[mass]`, `[boom]` and `[load_cell]` updated in place
//! (through `toml_edit`): every other table, key, comment and blank line is kept verbatim, and
//! each refitted value gets a `# fitted: …` comment.

use std::io::Write;
use std::path::{Path, PathBuf};

use telestab_machine::{calibrate, CgTable, LoadCellFit, LoadCellTable, MachineFile};

/// Arguments of `telestab calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Machine file to refit. Its [mass]/[boom] assumptions (boom pivot, base section,
    /// gyration, ranges) are kept; a geometry-only file gets the reference defaults.
    #[arg(long, value_name = "FILE")]
    pub machine: PathBuf,
    /// Measured CGs, CSV with columns ep, payload_kg, boom_angle_deg, extension_m, x_m, y_m,
    /// z_m, use_in_fit.
    #[arg(long, value_name = "FILE")]
    pub cg_table: PathBuf,
    /// Load-cell readings, CSV with columns row, payload_kg, boom_angle_deg, extension_m,
    /// reading_n, relation (eq|ge), use_in_fit. Without it the gain is kept.
    #[arg(long, value_name = "FILE")]
    pub loadcell_table: Option<PathBuf>,
    /// Fit the load-cell offset as well as the gain (needs readings over a range of loads).
    #[arg(long, requires = "loadcell_table")]
    pub fit_offset: bool,
    /// Write the calibrated machine file here (may be the input file itself).
    #[arg(long, value_name = "OUT.toml")]
    pub write: Option<PathBuf>,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn write_atomically(path: &Path, text: &str) -> Result<(), String> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// Runs `telestab calibrate`: prints the report to `out`, writes the machine file if asked.
/// An error is one line for the caller to print (exit code 2).
pub fn run(args: &CalibrateArgs, out: &mut dyn Write) -> Result<(), String> {
    let text = std::fs::read_to_string(&args.machine)
        .map_err(|e| format!("{}: cannot read: {e}", args.machine.display()))?;
    let cg_table = CgTable::load(&args.cg_table).map_err(|e| e.to_string())?;
    let load_cell_table = args
        .loadcell_table
        .as_deref()
        .map(LoadCellTable::load)
        .transpose()
        .map_err(|e| e.to_string())?;
    let fit = if args.fit_offset {
        LoadCellFit::GainAndOffset
    } else {
        LoadCellFit::GainOnly
    };
    let c = calibrate(
        &text,
        &args.machine,
        &cg_table,
        load_cell_table.as_ref(),
        fit,
    )
    .map_err(|e| e.to_string())?;

    if let Some(path) = &args.write {
        write_atomically(path, &c.toml)?;
        // What was written must load as it will be loaded.
        MachineFile::load(path).map_err(|e| e.to_string())?;
    }
    let io = |e: std::io::Error| format!("cannot write the report: {e}");
    if args.json {
        let value = serde_json::json!({
            "report": c.report,
            "written": args.write.as_ref().map(|p| p.display().to_string()),
        });
        serde_json::to_writer_pretty(&mut *out, &value).map_err(|e| e.to_string())?;
        writeln!(out).map_err(io)?;
    } else {
        write!(out, "{}", c.report).map_err(io)?;
        if let Some(path) = &args.write {
            writeln!(out)
                .and_then(|()| writeln!(out, "wrote {}", path.display()))
                .map_err(io)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use telestab_machine::{REFERENCE_TABLE4_CSV, REFERENCE_TABLE6_CSV, REFERENCE_TOML};

    /// A scratch directory with the reference files, unique per test.
    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("telestab-calibrate-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("reference.toml"), REFERENCE_TOML).unwrap();
        std::fs::write(dir.join("table4.csv"), REFERENCE_TABLE4_CSV).unwrap();
        std::fs::write(dir.join("table6.csv"), REFERENCE_TABLE6_CSV).unwrap();
        dir
    }

    fn args(dir: &Path) -> CalibrateArgs {
        CalibrateArgs {
            machine: dir.join("reference.toml"),
            cg_table: dir.join("table4.csv"),
            loadcell_table: Some(dir.join("table6.csv")),
            fit_offset: false,
            write: Some(dir.join("out.toml")),
            json: false,
        }
    }

    #[test]
    fn refit_of_the_reference_prints_the_report_and_writes_a_loadable_file() {
        let dir = scratch("text");
        let mut out = Vec::new();
        run(&args(&dir), &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("unladen mass     2700 ± 44 kg"), "{text}");
        assert!(text.contains("EP-12"), "{text}");
        assert!(text.contains("gain 0.4679 (offset 0.0 N held"), "{text}");
        assert!(text.ends_with(&format!("wrote {}\n", dir.join("out.toml").display())));
        let written = MachineFile::load(&dir.join("out.toml")).unwrap();
        assert_eq!(written.mass, MachineFile::reference().mass);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn json_report_parses() {
        let dir = scratch("json");
        let mut a = args(&dir);
        a.json = true;
        a.write = None;
        let mut out = Vec::new();
        run(&a, &mut out).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["report"]["fit"]["rows"].as_array().unwrap().len(), 12);
        assert!(v["report"]["load_cell"]["gain"].as_f64().unwrap() > 0.4);
        assert!(v["written"].is_null());
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn errors_are_one_line_naming_the_file() {
        let dir = scratch("err");
        let mut a = args(&dir);
        a.cg_table = dir.join("missing.csv");
        let e = run(&a, &mut Vec::new()).unwrap_err();
        assert!(e.contains("missing.csv: cannot read"), "{e}");
        assert!(!e.contains('\n'));
        let bad = REFERENCE_TOML.replace("wheelbase_m = 1.75 ", "wheelbase_m = -1 ");
        std::fs::write(dir.join("bad.toml"), bad).unwrap();
        a.cg_table = dir.join("table4.csv");
        a.machine = dir.join("bad.toml");
        let e = run(&a, &mut Vec::new()).unwrap_err();
        let line = REFERENCE_TOML
            .lines()
            .position(|l| l.starts_with("wheelbase_m"))
            .unwrap()
            + 1;
        let expect = format!("bad.toml:{line}: [geometry] wheelbase_m = -1 is outside [0.3, 10]");
        assert!(e.contains(&expect), "{e}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
