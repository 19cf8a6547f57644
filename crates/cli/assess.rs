//! `telestab assess` and `telestab tilt-limit`: the paper's Table 3 template as commands.

use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use serde_json::{json, Map, Value};
use telestab_kernel::{
    tilt_limit, Assessment, Attitude, AxleMode, MassState, Monitor, MonitorConfig, ReactionModel,
    Sample, Side, Support,
};
use telestab_machine::MachineFile;

/// Radius of gyration assumed for a `--cg` override, m (only the SI's critical roll rate
/// depends on it).
pub const OVERRIDE_GYRATION_M: f64 = 0.8;

/// `--axle`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxleArg {
    /// Free oscillating rear axle (support triangle FR–FL–P).
    Free,
    /// Rear axle locked to the chassis (four tyres).
    Locked,
    /// Free within the machine's stops (Phase I / at stop / Phase II).
    Stops,
}

impl From<AxleArg> for AxleMode {
    fn from(a: AxleArg) -> AxleMode {
        match a {
            AxleArg::Free => AxleMode::Free,
            AxleArg::Locked => AxleMode::Locked,
            AxleArg::Stops => AxleMode::Stops,
        }
    }
}

/// `--model`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelArg {
    /// Normal reactions in the platform frame; in-plane loads overturn.
    Platform,
    /// The paper's eqs 29–33: vertical reactions in the global frame.
    Paper,
}

impl From<ModelArg> for ReactionModel {
    fn from(m: ModelArg) -> ReactionModel {
        match m {
            ModelArg::Platform => ReactionModel::Platform,
            ModelArg::Paper => ReactionModel::Paper,
        }
    }
}

fn model_name(m: ReactionModel) -> &'static str {
    match m {
        ReactionModel::Platform => "platform",
        ReactionModel::Paper => "paper",
    }
}

/// Parses `X,Y,Z` (three finite numbers).
pub fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected three comma-separated numbers, got {s:?}"));
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(parts) {
        let v: f64 = p.parse().map_err(|_| format!("{p:?} is not a number"))?;
        if !v.is_finite() {
            return Err(format!("{p:?} is not finite"));
        }
        *o = v;
    }
    Ok(out)
}

fn parse_finite(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{s:?} is not finite"))
    }
}

/// The machine and configuration options shared by `assess` and `tilt-limit`.
#[derive(clap::Args, Debug, Clone)]
pub struct ConfigArgs {
    /// Machine file (TOML; at least `[geometry]`).
    #[arg(long)]
    pub machine: PathBuf,
    /// CG override X,Y,Z in metres, machine frame (x forward, y left, z up; origin on the
    /// ground below the rear-axle centre).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub cg: Option<[f64; 3]>,
    /// Payload, kg (default 0).
    #[arg(long, value_parser = parse_finite)]
    pub payload: Option<f64>,
    /// Boom angle, degrees (default: the machine's lowest).
    #[arg(long = "boom-angle", value_parser = parse_finite, allow_hyphen_values = true)]
    pub boom_angle: Option<f64>,
    /// Telescopic extension, m (default 0).
    #[arg(long, value_parser = parse_finite)]
    pub extension: Option<f64>,
    /// Total mass override, kg.
    #[arg(long, value_parser = parse_finite)]
    pub mass: Option<f64>,
    /// Rear-axle configuration.
    #[arg(long, value_enum, default_value = "free")]
    pub axle: AxleArg,
    /// Load-transfer formulation.
    #[arg(long, value_enum, default_value = "platform")]
    pub model: ModelArg,
}

/// `telestab assess`.
#[derive(clap::Args, Debug, Clone)]
pub struct AssessArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Platform tilt α, degrees (α > 0 puts the +x end down at heading 0).
    #[arg(long, default_value = "0", value_parser = parse_finite, allow_hyphen_values = true)]
    pub tilt: f64,
    /// Heading β about the platform normal, degrees.
    #[arg(long, default_value = "0", value_parser = parse_finite, allow_hyphen_values = true)]
    pub heading: f64,
    /// Vehicle acceleration AX,AY,AZ in m/s², machine frame (braking forward: AX < 0).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub accel: Option<[f64; 3]>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `telestab tilt-limit`.
#[derive(clap::Args, Debug, Clone)]
pub struct TiltLimitArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Heading β about the platform normal, degrees.
    #[arg(long, value_parser = parse_finite, allow_hyphen_values = true)]
    pub heading: f64,
    /// Print one JSON object (the default: the contract is that `tilt-limit` prints
    /// it; the flag is kept for symmetry with `assess --json`).
    #[arg(long, conflicts_with = "text")]
    pub json: bool,
    /// Print one human-readable line instead of the JSON object.
    #[arg(long)]
    pub text: bool,
}

/// A resolved configuration: the monitor, the mass state and the inputs that made it.
pub struct Resolved {
    /// The machine file.
    pub file: MachineFile,
    /// Monitor set up for the machine.
    pub monitor: Monitor,
    /// Mass state assessed.
    pub state: MassState,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Boom angle used, rad.
    pub boom_angle_rad: f64,
    /// Extension used, m.
    pub extension_m: f64,
}

/// Loads the machine and resolves CG and mass from the options.
pub fn resolve(c: &ConfigArgs) -> Result<Resolved, String> {
    let file = MachineFile::load(&c.machine).map_err(|e| e.to_string())?;
    let axle: AxleMode = c.axle.into();
    let model: ReactionModel = c.model.into();
    let payload_kg = c.payload.unwrap_or(0.0);
    if payload_kg < 0.0 {
        return Err(format!("--payload {payload_kg} kg is negative"));
    }
    let boom_angle_rad = match (c.boom_angle, file.mass) {
        (Some(d), _) => d.to_radians(),
        (None, Some(m)) => m.boom.min_angle_rad,
        (None, None) => 0.0,
    };
    let extension_m = c.extension.unwrap_or(0.0);
    let kernel = |e: telestab_kernel::KernelError| format!("{}: {e}", c.machine.display());
    let modelled = match file.mass {
        Some(m) if c.cg.is_none() => Some(
            m.state(boom_angle_rad, extension_m, payload_kg)
                .map_err(kernel)?,
        ),
        Some(m) if c.mass.is_none() => Some(
            m.state(boom_angle_rad, extension_m, payload_kg)
                .map_err(kernel)?,
        ),
        _ => None,
    };
    let state = match (c.cg, modelled) {
        (Some(cg), _) => {
            let mass = match (c.mass, modelled) {
                (Some(m), _) => m,
                (None, Some(s)) => s.mass_kg,
                (None, None) => {
                    return Err(format!(
                        "{} has no mass model: give --mass with --cg",
                        c.machine.display()
                    ))
                }
            };
            MassState::point(mass, Point3::new(cg[0], cg[1], cg[2]), OVERRIDE_GYRATION_M)
                .map_err(kernel)?
        }
        (None, Some(mut s)) => {
            if let Some(m) = c.mass {
                if m.is_nan() || m <= 0.0 {
                    return Err(format!("--mass {m} kg must be positive"));
                }
                s.inertia_kgm2 *= m / s.mass_kg;
                s.mass_kg = m;
            }
            s
        }
        (None, None) => {
            return Err(format!(
                "{} has no mass model ([mass] and [boom]): give --cg and --mass",
                c.machine.display()
            ))
        }
    };
    // The machine frame's origin is on the ground: a CG at or below it is a wrong input,
    // whatever a reaction or a limit could still be computed from it.
    if state.cg_m.z <= 0.0 || !state.cg_m.z.is_finite() {
        return Err(format!(
            "the CG is at z = {} m (machine frame), at or below the ground: it must be above it",
            state.cg_m.z
        ));
    }
    let monitor = match file.machine() {
        Ok(machine) => Monitor::new(
            machine,
            MonitorConfig::for_machine(&machine, axle, model).map_err(kernel)?,
        ),
        Err(_) => Monitor::without_mass_model(
            file.geometry,
            file.tyres,
            file.load_cell,
            MonitorConfig::for_nominal_state(&file.geometry, &state, axle, model)
                .map_err(kernel)?,
        ),
    }
    .map_err(kernel)?;
    Ok(Resolved {
        file,
        monitor,
        state,
        payload_kg,
        boom_angle_rad,
        extension_m,
    })
}

fn round(v: f64, digits: i32) -> Value {
    if v.is_finite() {
        let k = 10f64.powi(digits);
        json!((v * k).round() / k)
    } else {
        Value::Null
    }
}

fn rounded(v: &[f64], digits: i32) -> Value {
    Value::Array(v.iter().map(|x| round(*x, digits)).collect())
}

/// Evaluates one configuration.
pub fn assess(args: &AssessArgs) -> Result<(Resolved, Assessment), String> {
    let r = resolve(&args.config)?;
    let accel = args.accel.unwrap_or([0.0; 3]);
    if args.tilt.abs() > 89.0 {
        return Err(format!("--tilt {} is outside [-89, 89] degrees", args.tilt));
    }
    let attitude = Attitude::from_platform(args.tilt.to_radians(), args.heading.to_radians());
    let mut sample = Sample::at_rest(0, attitude, r.boom_angle_rad, r.extension_m, r.payload_kg);
    sample.accel_mps2 = Vector3::new(accel[0], accel[1], accel[2]);
    let a = r
        .monitor
        .assess_mass(&sample, &r.state, r.payload_kg, false)
        .map_err(|e| format!("{}: {e}", args.config.machine.display()))?;
    Ok((r, a))
}

/// The `assess --json` object.
pub fn assessment_json(args: &AssessArgs, r: &Resolved, a: &Assessment) -> Value {
    let mut planes = Map::new();
    let mut margin = Map::new();
    let mut force = Map::new();
    let mut normalised = Map::new();
    for side in [Side::Right, Side::Left, Side::Front, Side::Rear] {
        if let Some(face) = a.pyramid.side(side) {
            planes.insert(side.name().into(), rounded(&face.plane, 6));
            margin.insert(
                side.name().into(),
                round(face.plane_angle_rad.to_degrees(), 4),
            );
            force.insert(
                side.name().into(),
                round(face.force_angle_rad.to_degrees(), 4),
            );
            normalised.insert(side.name().into(), round(a.side(side).normalised, 4));
        }
    }
    planes.insert("support".into(), rounded(&a.pyramid.support_plane, 6));
    let n = a.reactions.normal_n;
    let reactions = match a.support {
        Support::FreePivot => {
            json!({"fr": round(n[0], 2), "fl": round(n[1], 2), "rear": round(a.reactions.rear_axle_n, 2)})
        }
        Support::FourWheel { .. } => {
            json!({"fr": round(n[0], 2), "fl": round(n[1], 2), "rl": round(n[3], 2), "rr": round(n[2], 2)})
        }
    };
    let lifted: Vec<&str> = ["fr", "fl", "rr", "rl"]
        .iter()
        .zip(a.reactions.lifted)
        .filter(|(_, l)| *l)
        .map(|(n, _)| *n)
        .collect();
    let accel = args.accel.unwrap_or([0.0; 3]);
    json!({
        "machine": r.file.name,
        "model": model_name(r.monitor.config().model),
        "axle": r.monitor.config().axle.name(),
        "tilt_deg": args.tilt,
        "heading_deg": args.heading,
        "accel_mps2": accel,
        "cg_m": rounded(&[a.mass.cg_m.x, a.mass.cg_m.y, a.mass.cg_m.z], 6),
        "mass_kg": round(a.mass.mass_kg, 3),
        "payload_kg": a.payload_kg,
        "force_n": rounded(&[a.load.force_n.x, a.load.force_n.y, a.load.force_n.z], 3),
        "planes": planes,
        "margin_deg": margin,
        "force_angle_deg": force,
        "normalised_margin": normalised,
        "reactions_n": reactions,
        "rear_wheels_n": {"rl": round(n[3], 2), "rr": round(n[2], 2)},
        "lifted": lifted,
        "equilibrium": a.reactions.equilibrium,
        "critical": a.critical.name(),
        "min_margin_deg": round(a.min_margin_rad.to_degrees(), 4),
        "phase": a.phase.name(),
        "indices": {
            "ssf": round(a.indices.ssf, 4),
            "ltr": round(a.indices.ltr, 4),
            "lltr": round(a.indices.lltr, 4),
            "si": round(a.indices.si, 3),
        },
    })
}

/// A human-readable table of one assessment.
pub fn assessment_text(args: &AssessArgs, r: &Resolved, a: &Assessment) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let cg = a.mass.cg_m;
    let _ = writeln!(
        s,
        "machine {}  model {}  axle {}  phase {}",
        r.file.name,
        model_name(r.monitor.config().model),
        r.monitor.config().axle.name(),
        a.phase.name()
    );
    let _ = writeln!(
        s,
        "tilt {:.2}°  heading {:.2}°  mass {:.1} kg  CG ({:.4}, {:.4}, {:.4}) m",
        args.tilt, args.heading, a.mass.mass_kg, cg.x, cg.y, cg.z
    );
    let _ = writeln!(
        s,
        "{:<8} {:>9} {:>9} {:>9} {:>9} {:>10} {:>11}",
        "face", "A", "B", "C", "D", "margin °", "force-ang °"
    );
    for side in [Side::Right, Side::Left, Side::Front, Side::Rear] {
        if let Some(f) = a.pyramid.side(side) {
            let _ = writeln!(
                s,
                "{:<8} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>10.2} {:>11.2}",
                side.name(),
                f.plane[0],
                f.plane[1],
                f.plane[2],
                f.plane[3],
                f.plane_angle_rad.to_degrees(),
                f.force_angle_rad.to_degrees()
            );
        }
    }
    let p = a.pyramid.support_plane;
    let _ = writeln!(
        s,
        "{:<8} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
        "support", p[0], p[1], p[2], p[3]
    );
    let n = a.reactions.normal_n;
    let _ = writeln!(
        s,
        "reactions N: fr {:.0}  fl {:.0}  rr {:.0}  rl {:.0}  (rear axle {:.0}){}",
        n[0],
        n[1],
        n[2],
        n[3],
        a.reactions.rear_axle_n,
        if a.reactions.equilibrium {
            ""
        } else {
            "  NOT IN EQUILIBRIUM: tipping"
        }
    );
    let _ = writeln!(
        s,
        "critical {}  ({:.2}°)   SSF {:.3}  LTR {:.3}  LLTR {:.3}  SI {:.1}",
        a.critical.name(),
        a.min_margin_rad.to_degrees(),
        a.indices.ssf,
        a.indices.ltr,
        a.indices.lltr,
        a.indices.si
    );
    s
}

/// Runs `telestab assess`.
pub fn run_assess(args: &AssessArgs, out: &mut dyn std::io::Write) -> Result<(), String> {
    let (r, a) = assess(args)?;
    let text = if args.json {
        assessment_json(args, &r, &a).to_string() + "\n"
    } else {
        assessment_text(args, &r, &a)
    };
    out.write_all(text.as_bytes())
        .map_err(|e| format!("writing output: {e}"))
}

/// Runs `telestab tilt-limit`.
pub fn run_tilt_limit(args: &TiltLimitArgs, out: &mut dyn std::io::Write) -> Result<(), String> {
    let r = resolve(&args.config)?;
    let lim = tilt_limit(
        &r.file.geometry,
        &r.file.tyres,
        &r.state,
        args.heading.to_radians(),
        args.config.axle.into(),
        args.config.model.into(),
    )
    .map_err(|e| format!("{}: {e}", args.config.machine.display()))?;
    let (tilt, lifting, tip) = match lim {
        Some(l) => (
            round(l.tilt_rad.to_degrees(), 4),
            json!(l.lifting.name()),
            l.tip_tilt_rad
                .map_or(Value::Null, |t| round(t.to_degrees(), 4)),
        ),
        None => (Value::Null, Value::Null, Value::Null),
    };
    let text = if !args.text {
        json!({
            "tilt_deg": tilt,
            "lifting": lifting,
            "tip_tilt_deg": tip,
            "heading_deg": args.heading,
            "axle": AxleMode::from(args.config.axle).name(),
            "model": model_name(args.config.model.into()),
            "cg_m": [r.state.cg_m.x, r.state.cg_m.y, r.state.cg_m.z],
            "mass_kg": r.state.mass_kg,
        })
        .to_string()
            + "\n"
    } else {
        match lim {
            Some(l) => format!(
                "first lift-off at {:.2}° ({}); tips at {}\n",
                l.tilt_rad.to_degrees(),
                l.lifting.name(),
                l.tip_tilt_rad
                    .map_or("> 89°".to_string(), |t| format!("{:.2}°", t.to_degrees()))
            ),
            None => "no reaction reaches zero below 89°\n".to_string(),
        }
    };
    out.write_all(text.as_bytes())
        .map_err(|e| format!("writing output: {e}"))
}
