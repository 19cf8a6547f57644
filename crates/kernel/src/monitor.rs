//! One entry point per cycle: [`Monitor::step`] turns a [`Sample`] of measured inputs into an
//! [`Assessment`]: mass and CG, loads, reactions, the stability pyramid of the current
//! rear-axle phase, every margin, the indices, and the load-cell cross-check.
//!
//! The measured rear-axle load is used as an EN 15000 LLMI uses it: the frontal margin is
//! also computed from it directly (`front_margin_from_load_cell_rad`), and its residual
//! against the predicted rear reaction either estimates an unknown payload or, when the
//! payload is known, flags a model mismatch (wrong attachment, wrong machine file).
//!
//! Same inputs, same outputs, bit for bit: time is passed in, nothing is read from the world.
//!
//! Speed: what does not depend on the sample (the supports' pyramid bases and tyre ground)
//! is prepared in [`Monitor::new`]; each step writes its assessment in place, inside the
//! monitor. [`Monitor::step_ref`] lends it out; [`Monitor::step`] copies it (≈ 1.5 KB).

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};

use crate::geometry::SupportPolygon;

use crate::cg::MassModel;
use crate::cg::MassState;
use crate::error::{check_input, check_param, Field, KernelError};
use crate::frames::Attitude;
use crate::geometry::{ContactId, Geometry, Side};
use crate::indices::{lltr, ltr, ssf, stability_index_of_squares, Indices, RollEnergy};
use crate::loads::{resultant_load, FunctionalLoad, Load, MAX_FUNCTIONAL_LOADS};
use crate::machine::{LoadCell, LoadCellInverse, Machine, Tyres};
use crate::pyramid::{Pyramid, PyramidBase};
use crate::rear_axle::{AxleMode, Phase};
use crate::transfer::{
    four_wheel_reactions, reactions, ReactionModel, Reactions, Support, TyreGround, WHEELS,
};
use crate::trig;
use crate::Input;

/// One cycle's measured inputs (SI, machine frame; see [`crate::frames`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Sample time, ns since an arbitrary epoch; must not decrease.
    pub t_ns: u64,
    /// Chassis attitude from the inclinometer.
    pub attitude: Attitude,
    /// Roll rate about machine +x, rad/s.
    pub roll_rate_rad_s: f64,
    /// Pitch rate about machine +y, rad/s.
    pub pitch_rate_rad_s: f64,
    /// Vehicle acceleration, machine frame, gravity removed, m/s².
    pub accel_mps2: Vector3<f64>,
    /// Boom angle as the sensor reports it, rad.
    pub boom_angle_rad: f64,
    /// Telescopic extension, m.
    pub boom_extension_m: f64,
    /// Payload, kg; `None` when not measured (then estimated from the load cell).
    pub payload_kg: Option<f64>,
    /// Rear-axle load-cell reading, N; `None` when the machine has no cell.
    pub rear_axle_load_n: Option<f64>,
    /// Rear-axle angle relative to the chassis, rad ([`Input::AxleAngle`]); `None` when the
    /// machine has no such sensor (then the phase is inferred from the reactions).
    pub axle_angle_rad: Option<f64>,
    /// Functional inertial loads of moving masses; the first `functional_len` are used.
    pub functional: [FunctionalLoad; MAX_FUNCTIONAL_LOADS],
    /// How many entries of `functional` are in use.
    pub functional_len: usize,
}

impl Sample {
    /// A machine at rest at `attitude` with the given boom and payload, no other inputs.
    pub fn at_rest(
        t_ns: u64,
        attitude: Attitude,
        boom_angle_rad: f64,
        boom_extension_m: f64,
        payload_kg: f64,
    ) -> Sample {
        Sample {
            t_ns,
            attitude,
            roll_rate_rad_s: 0.0,
            pitch_rate_rad_s: 0.0,
            accel_mps2: Vector3::zeros(),
            boom_angle_rad,
            boom_extension_m,
            payload_kg: Some(payload_kg),
            rear_axle_load_n: None,
            axle_angle_rad: None,
            functional: [FunctionalLoad {
                mass_kg: 0.0,
                position_m: Point3::origin(),
                accel_rel_mps2: Vector3::zeros(),
            }; MAX_FUNCTIONAL_LOADS],
            functional_len: 0,
        }
    }

    /// The functional loads in use.
    pub fn functional(&self) -> &[FunctionalLoad] {
        &self.functional[..self.functional_len.min(MAX_FUNCTIONAL_LOADS)]
    }
}

/// Reference values for the normalised margin of eq 18:
/// `ᾱ = θ·|F| / (θ_nom·|F_nom|)`, per side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nominal {
    /// Nominal plane-angle margin per side `[front, rear, left, right]`, rad.
    pub margin_rad: [f64; 4],
    /// Nominal resultant force (the unladen machine's weight), N.
    pub force_n: f64,
}

impl Nominal {
    /// Per side, the factor `1/(θ_nom·|F_nom|)` that turns `θ·|F|` into the normalised
    /// margin (a monitor keeps it: multiplications each cycle instead of divisions).
    pub fn per_unit(&self) -> [f64; 4] {
        self.margin_rad.map(|m| 1.0 / (m * self.force_n))
    }
}

/// Monitor configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MonitorConfig {
    /// How the rear axle is fitted.
    pub axle: AxleMode,
    /// Load-transfer formulation.
    pub model: ReactionModel,
    /// Normalisation of margins.
    pub nominal: Nominal,
    /// Axle angle within this of the stop counts as "at the stop", rad.
    pub stop_band_rad: f64,
    /// A load-cell residual larger than this flags a model mismatch, N (rear-axle reaction).
    pub mismatch_tolerance_n: f64,
    /// Largest accepted |pitch| and |roll|, rad.
    pub max_attitude_rad: f64,
    /// Largest accepted |angular rate|, rad/s.
    pub max_rate_rad_s: f64,
    /// Largest accepted |acceleration| component, m/s².
    pub max_accel_mps2: f64,
    /// Accepted load-cell reading range, N.
    pub load_cell_range_n: (f64, f64),
}

impl MonitorConfig {
    /// Defaults for `machine`: nominal margins of the unladen machine on level ground with the
    /// boom at its lowest angle and retracted (front/left/right from the support of `axle`,
    /// rear from the four-wheel rectangle).
    pub fn for_machine(
        machine: &Machine,
        axle: AxleMode,
        model: ReactionModel,
    ) -> Result<MonitorConfig, KernelError> {
        machine.validate()?;
        let b = &machine.mass.boom;
        let state = machine.mass.state(b.min_angle_rad, 0.0, 0.0)?;
        MonitorConfig::for_nominal_state(&machine.geometry, &state, axle, model)
    }

    /// Defaults with the nominal margins of `state` on level ground (for a machine known only
    /// by its geometry and one CG).
    pub fn for_nominal_state(
        geometry: &Geometry,
        state: &MassState,
        axle: AxleMode,
        model: ReactionModel,
    ) -> Result<MonitorConfig, KernelError> {
        let load = Load::gravity(state.mass_kg, &-Vector3::z());
        let tri = Pyramid::new(&geometry.free_pivot_triangle(), &state.cg_m, &load)?;
        let rect = Pyramid::new(&geometry.four_wheel_polygon(0.0), &state.cg_m, &load)?;
        let own = if axle == AxleMode::Locked {
            &rect
        } else {
            &tri
        };
        let mut margin_rad = [0.0; 4];
        for side in Side::ALL {
            let face = own.side(side).or_else(|| rect.side(side));
            margin_rad[side.index()] = face.map_or(0.5, |f| f.plane_angle_rad.max(0.05));
        }
        Ok(MonitorConfig {
            axle,
            model,
            nominal: Nominal {
                margin_rad,
                force_n: state.weight_n(),
            },
            stop_band_rad: 0.5f64.to_radians(),
            mismatch_tolerance_n: 0.05 * state.weight_n(),
            max_attitude_rad: 60f64.to_radians(),
            max_rate_rad_s: 10.0,
            max_accel_mps2: 50.0,
            load_cell_range_n: (-1.0e5, 1.0e6),
        })
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), KernelError> {
        for m in self.nominal.margin_rad {
            check_param(m, 1e-3, 1.6, Field::NominalMargin)?;
        }
        check_param(self.nominal.force_n, 1.0, 1e8, Field::NominalMargin)?;
        check_param(self.stop_band_rad, 0.0, 0.2, Field::Threshold)?;
        check_param(self.mismatch_tolerance_n, 0.0, 1e8, Field::Threshold)?;
        check_param(self.max_attitude_rad, 0.0, 1.6, Field::Threshold)?;
        check_param(self.max_rate_rad_s, 0.0, 100.0, Field::Threshold)?;
        check_param(self.max_accel_mps2, 0.0, 1000.0, Field::Threshold)?;
        check_param(
            self.load_cell_range_n.0,
            -1e9,
            self.load_cell_range_n.1,
            Field::LoadCell,
        )?;
        check_param(
            self.load_cell_range_n.1,
            self.load_cell_range_n.0,
            1e9,
            Field::LoadCell,
        )
    }
}

/// Margins of one side of the machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SideMargin {
    /// Whether the current support polygon has an edge on this side.
    pub present: bool,
    /// Plane-angle margin, rad, + stable (the Table 3/4 measure).
    pub plane_angle_rad: f64,
    /// Force-angle margin, rad, + stable.
    pub force_angle_rad: f64,
    /// Normalised margin (eq 18), 1 = nominal.
    pub normalised: f64,
    /// The edge's end points.
    pub ends: (ContactId, ContactId),
}

impl SideMargin {
    /// A side the support polygon has no edge on.
    pub const ABSENT: SideMargin = SideMargin {
        present: false,
        plane_angle_rad: f64::INFINITY,
        force_angle_rad: f64::INFINITY,
        normalised: f64::INFINITY,
        ends: (ContactId::Pivot, ContactId::Pivot),
    };
}

/// The load-cell cross-check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadCellCheck {
    /// Reading, N.
    pub measured_n: f64,
    /// Reading the model predicts for the assessed configuration, N.
    pub predicted_n: f64,
    /// Rear-axle reaction implied by the reading minus the predicted one, N.
    pub residual_n: f64,
    /// Frontal margin computed from the measured rear-axle load alone, rad: the angle,
    /// in the machine's x–z plane, between the force line through the CG and the line from
    /// the CG to the front axle, with the force's ground point taken from the measured
    /// front/rear split.
    pub front_margin_from_load_cell_rad: f64,
    /// Payload estimated from the reading, kg (when the sample's payload was `None`).
    pub payload_estimate_kg: Option<f64>,
    /// |residual| exceeds the configured tolerance with a measured payload.
    pub mismatch: bool,
}

/// Everything one cycle decides.
///
/// Aligned to a cache line (its 1 408 bytes are 22 of them): copied out of the monitor by
/// [`Monitor::step`], it then moves without loads or stores split across lines.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(align(64))]
pub struct Assessment {
    /// Sample time, ns.
    pub t_ns: u64,
    /// Mass, CG and inertia used.
    pub mass: MassState,
    /// Payload used, kg (measured or estimated).
    pub payload_kg: f64,
    /// Resultant load at the CG, machine frame.
    pub load: Load,
    /// Reactions per tyre.
    pub reactions: Reactions,
    /// Rear-axle phase.
    pub phase: Phase,
    /// The support used.
    pub support: Support,
    /// Support polygon of the pyramid.
    pub polygon: SupportPolygon,
    /// The stability pyramid.
    pub pyramid: Pyramid,
    /// Normalised margin (eq 18) per side, `[front, rear, left, right]`, infinite for a side
    /// the polygon has no edge on (see [`Assessment::side`]).
    pub normalised: [f64; 4],
    /// Side with the smallest plane-angle margin.
    pub critical: Side,
    /// That margin, rad.
    pub min_margin_rad: f64,
    /// Smallest normalised margin over the present sides.
    pub min_normalised: f64,
    /// Indices.
    pub indices: Indices,
    /// Load-cell cross-check, when the sample had a reading.
    pub load_cell: Option<LoadCellCheck>,
}

impl Assessment {
    /// A placeholder that [`Monitor`] fills in place.
    fn empty() -> Assessment {
        let zero = Point3::origin();
        Assessment {
            t_ns: 0,
            mass: MassState {
                mass_kg: 0.0,
                cg_m: zero,
                inertia_kgm2: Matrix3::zeros(),
                payload_cg_m: zero,
                moving_cg_m: zero,
            },
            payload_kg: 0.0,
            load: Load {
                force_n: Vector3::zeros(),
                moment_nm: Vector3::zeros(),
            },
            reactions: Reactions {
                normal_n: [0.0; 4],
                rear_axle_n: 0.0,
                rear_resultant_y_m: 0.0,
                lifted: [false; 4],
                equilibrium: false,
            },
            phase: Phase::PhaseI,
            support: Support::FreePivot,
            polygon: SupportPolygon::EMPTY,
            pyramid: Pyramid::EMPTY,
            normalised: [f64::INFINITY; 4],
            critical: Side::Front,
            min_margin_rad: 0.0,
            min_normalised: 0.0,
            indices: Indices {
                ssf: 0.0,
                ltr: 0.0,
                lltr: 0.0,
                si: 0.0,
                critical_roll_rad: 0.0,
                critical_roll_rate_rad_s: 0.0,
            },
            load_cell: None,
        }
    }

    /// Margins of one side: its most critical face's, or [`SideMargin::ABSENT`].
    pub fn side(&self, side: Side) -> SideMargin {
        match self.pyramid.side(side) {
            Some(face) => SideMargin {
                present: true,
                plane_angle_rad: face.plane_angle_rad,
                force_angle_rad: face.force_angle_rad,
                normalised: self.normalised[side.index()],
                ends: face.ends,
            },
            None => SideMargin::ABSENT,
        }
    }

    /// Margins of every side, `[front, rear, left, right]`.
    pub fn sides(&self) -> [SideMargin; 4] {
        Side::ALL.map(|side| self.side(side))
    }
}

/// What a monitor prepares once for the supports it meets every cycle: the free-pivot
/// triangle's pyramid base, and for the four-wheel support with the axle centred and at
/// either stop the ground under the tyres and the pyramid bases of all four tyres and of
/// each three (one lifted).
#[derive(Clone, Copy, Debug)]
struct Bases {
    free_pivot: PyramidBase,
    /// Axle centred, at `+stop`, at `−stop`; per angle indexed by the lifted tyre
    /// ([`WHEELS`] order), or [`ALL_FOUR`] for none.
    four_wheel: [[PyramidBase; 5]; 3],
    ground: [TyreGround; 3],
    stop_rad: f64,
}

/// Index of the four-tyre base in [`Bases::four_wheel`].
const ALL_FOUR: usize = 4;

impl Bases {
    fn new(g: &Geometry, tyres: &Tyres) -> Bases {
        let stop = g.axle_stop_rad;
        let angles = [0.0, stop, -stop];
        Bases {
            free_pivot: PyramidBase::new(&g.free_pivot_triangle()),
            four_wheel: angles.map(|a| core::array::from_fn(|j| Bases::four_wheel_base(g, a, j))),
            ground: angles.map(|a| TyreGround::new(g, tyres, a)),
            stop_rad: stop,
        }
    }

    /// The pyramid base of the four tyres at `axle_angle_rad`, without tyre `lifted`
    /// ([`WHEELS`] order; [`ALL_FOUR`] keeps all four).
    fn four_wheel_base(g: &Geometry, axle_angle_rad: f64, lifted: usize) -> PyramidBase {
        let full = g.four_wheel_polygon(axle_angle_rad);
        let kept = full.retain(|id| WHEELS.get(lifted) != Some(&id));
        PyramidBase::new(&kept.unwrap_or(full))
    }

    /// Which of the prepared four-wheel supports an axle angle is, if any.
    fn prepared(&self, axle_angle_rad: f64) -> Option<usize> {
        if axle_angle_rad == 0.0 {
            Some(0)
        } else if axle_angle_rad == self.stop_rad {
            Some(1)
        } else if axle_angle_rad == -self.stop_rad {
            Some(2)
        } else {
            None
        }
    }
}

/// The stability monitor of one machine: the machine model (fixed once built), the clock,
/// and the buffer the assessment is built in.
#[derive(Clone, Copy, Debug)]
pub struct Monitor {
    model: Model,
    last_t_ns: Option<u64>,
    assessment: Assessment,
    /// The prepared base `assessment.polygon` holds (see [`Model::assess_into`]).
    polygon_from: Option<usize>,
}

/// Everything a monitor knows of its machine, fixed once built.
#[derive(Clone, Copy, Debug)]
struct Model {
    geometry: Geometry,
    tyres: Tyres,
    load_cell: LoadCell,
    /// `load_cell`'s reading → reaction map, its gain inverted once.
    cell_inverse: LoadCellInverse,
    mass: Option<MassModel>,
    config: MonitorConfig,
    /// `config.nominal.per_unit()`.
    per_nominal: [f64; 4],
    bases: Bases,
}

impl Monitor {
    /// A monitor for `machine`; validates both.
    pub fn new(machine: Machine, config: MonitorConfig) -> Result<Monitor, KernelError> {
        machine.validate()?;
        config.validate()?;
        Ok(Monitor::of(Model::new(
            machine.geometry,
            machine.tyres,
            machine.load_cell,
            Some(machine.mass),
            config,
        )))
    }

    /// A monitor for a machine known only by its geometry: [`Monitor::assess_mass`] works
    /// with a given mass state (a CG and mass from elsewhere); [`Monitor::step`] reports
    /// [`KernelError::NoMassModel`].
    pub fn without_mass_model(
        geometry: Geometry,
        tyres: Tyres,
        load_cell: LoadCell,
        config: MonitorConfig,
    ) -> Result<Monitor, KernelError> {
        geometry.validate()?;
        tyres.validate()?;
        load_cell.validate()?;
        config.validate()?;
        Ok(Monitor::of(Model::new(
            geometry, tyres, load_cell, None, config,
        )))
    }

    fn of(model: Model) -> Monitor {
        Monitor {
            model,
            last_t_ns: None,
            assessment: Assessment::empty(),
            polygon_from: None,
        }
    }

    /// The machine's geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.model.geometry
    }

    /// The load cell.
    pub fn load_cell(&self) -> &LoadCell {
        &self.model.load_cell
    }

    /// The mass model, if any.
    pub fn mass_model(&self) -> Option<&MassModel> {
        self.model.mass.as_ref()
    }

    /// The configuration.
    pub fn config(&self) -> &MonitorConfig {
        &self.model.config
    }

    /// Assesses one sample.
    pub fn step(&mut self, s: &Sample) -> Result<Assessment, KernelError> {
        self.step_ref(s).copied()
    }

    /// [`Monitor::step`] without copying the assessment out: it lives in the monitor until
    /// the next step.
    pub fn step_ref(&mut self, s: &Sample) -> Result<&Assessment, KernelError> {
        if let Some(prev) = self.last_t_ns {
            if s.t_ns < prev {
                return Err(KernelError::TimeWentBackwards {
                    previous_ns: prev,
                    now_ns: s.t_ns,
                });
            }
        }
        let model = &self.model;
        model.check(s)?;
        let (payload_kg, estimated) = match (s.payload_kg, s.rear_axle_load_n) {
            (Some(p), _) => (p, false),
            (None, Some(reading)) => (model.payload_estimate(s, reading)?, true),
            (None, None) => {
                return Err(KernelError::NonFinite {
                    input: Input::Payload,
                })
            }
        };
        let mass_model = model.mass.as_ref().ok_or(KernelError::NoMassModel)?;
        let out = &mut self.assessment;
        mass_model.state_into(
            s.boom_angle_rad,
            s.boom_extension_m,
            payload_kg,
            &mut out.mass,
        )?;
        model.assess_into(s, payload_kg, estimated, &mut self.polygon_from, out)?;
        self.last_t_ns = Some(s.t_ns);
        Ok(&self.assessment)
    }

    /// Assesses a sample for a given mass state (a CG override, as `telestab assess --cg`).
    /// Does not advance the monitor's clock.
    pub fn assess_mass(
        &self,
        s: &Sample,
        mass: &MassState,
        payload_kg: f64,
        payload_estimated: bool,
    ) -> Result<Assessment, KernelError> {
        let mut out = Assessment::empty();
        out.mass = *mass;
        self.model
            .assess_into(s, payload_kg, payload_estimated, &mut None, &mut out)?;
        Ok(out)
    }
}

impl Model {
    /// The model of a validated machine and configuration, with what each cycle needs of
    /// them prepared.
    fn new(
        geometry: Geometry,
        tyres: Tyres,
        load_cell: LoadCell,
        mass: Option<MassModel>,
        config: MonitorConfig,
    ) -> Model {
        Model {
            geometry,
            tyres,
            load_cell,
            cell_inverse: load_cell.inverse(),
            mass,
            config,
            per_nominal: config.nominal.per_unit(),
            bases: Bases::new(&geometry, &tyres),
        }
    }

    fn check(&self, s: &Sample) -> Result<(), KernelError> {
        let c = &self.config;
        let (att, rate, acc) = (c.max_attitude_rad, c.max_rate_rad_s, c.max_accel_mps2);
        let (cell_lo, cell_hi) = c.load_cell_range_n;
        let axle = self.geometry.axle_stop_rad + 5f64.to_radians();
        let within = |v: f64, lim: f64| (v >= -lim) & (v <= lim);
        // The common case as one chain of comparisons, no branch per input (the limits are
        // validated finite, so a NaN or an infinity fails a comparison too); which input is
        // wrong only when one is.
        let cell = s.rear_axle_load_n.unwrap_or(cell_lo);
        let all_in = within(s.attitude.pitch_rad, att)
            & within(s.attitude.roll_rad, att)
            & within(s.roll_rate_rad_s, rate)
            & within(s.pitch_rate_rad_s, rate)
            & within(s.accel_mps2.x, acc)
            & within(s.accel_mps2.y, acc)
            & within(s.accel_mps2.z, acc)
            & (cell >= cell_lo)
            & (cell <= cell_hi)
            & within(s.axle_angle_rad.unwrap_or(0.0), axle);
        if !all_in {
            check_input(s.attitude.pitch_rad, -att, att, Input::Pitch)?;
            check_input(s.attitude.roll_rad, -att, att, Input::Roll)?;
            check_input(s.roll_rate_rad_s, -rate, rate, Input::RollRate)?;
            check_input(s.pitch_rate_rad_s, -rate, rate, Input::PitchRate)?;
            check_input(s.accel_mps2.x, -acc, acc, Input::AccelX)?;
            check_input(s.accel_mps2.y, -acc, acc, Input::AccelY)?;
            check_input(s.accel_mps2.z, -acc, acc, Input::AccelZ)?;
            check_input(cell, cell_lo, cell_hi, Input::RearAxleLoad)?;
            if let Some(x) = s.axle_angle_rad {
                check_input(x, -axle, axle, Input::AxleAngle)?;
            }
        }
        for f in s.functional() {
            for v in f.position_m.coords.iter().chain(f.accel_rel_mps2.iter()) {
                check_input(*v, -1e3, 1e3, Input::BoomAngle)?;
            }
            check_input(f.mass_kg, 0.0, 1e6, Input::Payload)?;
        }
        Ok(())
    }

    /// Reactions for one mass state under the sample's loading and a support.
    fn load_for(&self, s: &Sample, mass: &MassState) -> Load {
        resultant_load(
            mass.mass_kg,
            &mass.cg_m,
            &s.attitude.down_in_machine(),
            &s.accel_mps2,
            s.functional(),
        )
    }

    /// Reactions for one mass state under a load and a support. The paper model needs the
    /// global frame; the platform model does not, and skips building it.
    fn reactions_under(
        &self,
        s: &Sample,
        mass: &MassState,
        load: &Load,
        support: Support,
    ) -> Result<Reactions, KernelError> {
        if let (ReactionModel::Platform, Support::FourWheel { axle_angle_rad }) =
            (self.config.model, support)
        {
            if let Some(k) = self.bases.prepared(axle_angle_rad) {
                let ground = &self.bases.ground[k];
                return four_wheel_reactions(ground, &mass.cg_m, load);
            }
        }
        let global_from_machine = match self.config.model {
            ReactionModel::Paper => s.attitude.global_from_machine(),
            ReactionModel::Platform => Rotation3::identity(),
        };
        reactions(
            &self.geometry,
            &self.tyres,
            &mass.cg_m,
            load,
            &global_from_machine,
            support,
            self.config.model,
        )
    }

    /// Support, phase and reactions for the sample: the axle angle when measured, else inferred
    /// from the free-pivot reactions (a front tyre that would have to pull means the chassis
    /// has rolled about V1 onto the stop).
    fn support_phase_reactions(
        &self,
        s: &Sample,
        mass: &MassState,
        load: &Load,
    ) -> Result<(Support, Phase, Reactions), KernelError> {
        let stop = self.geometry.axle_stop_rad;
        let four = |a: f64| Support::FourWheel { axle_angle_rad: a };
        let (support, phase) = match self.config.axle {
            AxleMode::Free => (Support::FreePivot, Phase::PhaseI),
            AxleMode::Locked => (four(0.0), Phase::Locked),
            AxleMode::Stops => match s.axle_angle_rad {
                Some(a) if libm::fabs(a) >= stop - self.config.stop_band_rad => {
                    (four(a.clamp(-stop, stop)), Phase::AtStop)
                }
                Some(_) => (Support::FreePivot, Phase::PhaseI),
                None => {
                    let r = self.reactions_under(s, mass, load, Support::FreePivot)?;
                    // FL lifting = right tip = chassis left side up = + axle angle.
                    let angle = if r.normal_n[1] < 0.0 && r.normal_n[1] <= r.normal_n[0] {
                        stop
                    } else if r.normal_n[0] < 0.0 {
                        -stop
                    } else {
                        return Ok((Support::FreePivot, Phase::PhaseI, r));
                    };
                    (four(angle), Phase::AtStop)
                }
            },
        };
        let r = self.reactions_under(s, mass, load, support)?;
        Ok((support, phase, r))
    }

    fn payload_estimate(&self, s: &Sample, reading_n: f64) -> Result<f64, KernelError> {
        let m = self.mass.as_ref().ok_or(KernelError::NoMassModel)?;
        let p1 = m.max_payload_kg.max(100.0);
        let support = match self.config.axle {
            AxleMode::Locked => Support::FourWheel {
                axle_angle_rad: 0.0,
            },
            AxleMode::Free | AxleMode::Stops => Support::FreePivot,
        };
        let s0 = m.state(s.boom_angle_rad, s.boom_extension_m, 0.0)?;
        let s1 = m.state(s.boom_angle_rad, s.boom_extension_m, p1)?;
        let r0 = self
            .reactions_under(s, &s0, &self.load_for(s, &s0), support)?
            .rear_axle_n;
        let r1 = self
            .reactions_under(s, &s1, &self.load_for(s, &s1), support)?
            .rear_axle_n;
        let slope = (r1 - r0) / p1;
        if !(libm::fabs(slope) > 1e-9) {
            return Err(KernelError::Singular);
        }
        let target = self.cell_inverse.reaction_n(reading_n);
        Ok(((target - r0) / slope).clamp(0.0, m.max_payload_kg * 1.5))
    }

    /// The body of [`Monitor::assess_mass`] for the mass state in `out.mass`, writing into
    /// `out` field by field (the assessment is large; building it in place keeps it from
    /// being copied around). `polygon_from` names the prepared base `out.polygon` was last
    /// copied from, so an unchanged support is not copied again.
    fn assess_into(
        &self,
        s: &Sample,
        payload_kg: f64,
        payload_estimated: bool,
        polygon_from: &mut Option<usize>,
        out: &mut Assessment,
    ) -> Result<(), KernelError> {
        let g = &self.geometry;
        let mass = &out.mass;
        let load = self.load_for(s, mass);
        let (support, mut phase, reactions) = self.support_phase_reactions(s, mass, &load)?;
        // The support polygon: the prepared base, or the four-wheel polygon without the
        // tyres that have lifted (order kept, so it stays convex).
        let mut built = None;
        // Prepared bases: 0 the free pivot, 1 + 5·k + j the four-wheel ones.
        let mut from = None;
        let base = match support {
            Support::FreePivot => {
                from = Some(0);
                &self.bases.free_pivot
            }
            Support::FourWheel { axle_angle_rad } => {
                let lifted = &reactions.lifted;
                // The lifted tyre when one is; with none, or with two or more (fewer
                // than three contacts left: the machine tips), the four-tyre polygon.
                let subset = match lifted.iter().filter(|l| **l).count() {
                    1 => lifted.iter().position(|l| *l).unwrap_or(ALL_FOUR),
                    _ => ALL_FOUR,
                };
                match self.bases.prepared(axle_angle_rad) {
                    Some(k) => {
                        from = Some(1 + 5 * k + subset);
                        &self.bases.four_wheel[k][subset]
                    }
                    None => built.insert(Bases::four_wheel_base(g, axle_angle_rad, subset)),
                }
            }
        };
        if phase == Phase::AtStop && (reactions.lifted[0] || reactions.lifted[1]) {
            phase = Phase::PhaseII;
        }
        // The faces' parts that come from the edges alone are there when the polygon is.
        let refill = from.is_some() && *polygon_from == from;
        if !refill {
            // A pyramid that fails half-way leaves faces of two bases.
            *polygon_from = None;
        }
        base.pyramid_over(&mut out.pyramid, &mass.cg_m, &load, refill)?;
        if !refill {
            out.polygon.assign(base.polygon());
            *polygon_from = from;
        }
        let pyramid = &out.pyramid;

        let f_norm = load.force_n.norm();
        let mut min_norm = f64::INFINITY;
        for side in Side::ALL {
            out.normalised[side.index()] = match pyramid.side(side) {
                Some(face) => {
                    let normalised = face.plane_angle_rad * f_norm * self.per_nominal[side.index()];
                    min_norm = min_norm.min(normalised);
                    normalised
                }
                None => f64::INFINITY,
            };
        }
        let critical_face = pyramid.critical();
        out.critical = critical_face.side;
        out.min_margin_rad = critical_face.plane_angle_rad;
        out.min_normalised = min_norm;

        // Indices. The critical lateral side is the one with the smaller margin.
        let (left, right) = (pyramid.side(Side::Left), pyramid.side(Side::Right));
        let left_wins = match (left, right) {
            (Some(l), Some(r)) => l.plane_angle_rad < r.plane_angle_rad,
            (l, _) => l.is_some(),
        };
        let (lat, sign) = if left_wins {
            (left, -1.0)
        } else {
            (right, 1.0)
        };
        // Roll towards the side: + roll is rolled to the right.
        let (roll_toward, rate_toward) = (sign * s.attitude.roll_rad, sign * s.roll_rate_rad_s);
        let (crit_roll, energy) = match lat {
            Some(face) => (
                roll_toward.max(0.0) + face.force_angle_rad.max(0.0),
                RollEnergy::of(mass.mass_kg, &mass.inertia_kgm2, f_norm, face),
            ),
            None => (0.0, RollEnergy::NONE),
        };
        // (φ̇/φ̇_cri)² = φ̇²·I_axis / 2E.
        let rate = rate_toward.max(0.0);
        let rate_sq = rate * rate * energy.inertia_kgm2;
        out.indices = Indices {
            ssf: ssf(g.mean_track_m(), mass.cg_m.z),
            ltr: ltr(&reactions),
            lltr: lltr(&reactions),
            si: stability_index_of_squares(roll_toward, crit_roll, rate_sq, energy.twice_energy_j),
            critical_roll_rad: crit_roll,
            critical_roll_rate_rad_s: energy.critical_rate(),
        };

        out.load_cell = s.rear_axle_load_n.map(|reading| {
            let cell = &self.load_cell;
            let predicted = cell.reading_n(reactions.rear_axle_n);
            let from_cell = self.cell_inverse.reaction_n(reading);
            let residual = from_cell - reactions.rear_axle_n;
            let total = reactions.total_n();
            let b = g.wheelbase_m;
            let (xg, zg) = (mass.cg_m.x, mass.cg_m.z);
            // The centre of pressure the cell implies, x_cp = b·(1 − reaction/total), and the
            // margin atan2(b − x_G, z_G) − atan2(x_cp − x_G, z_G) as one atan2 of
            // (z_G·(u − v), z_G² + u·v), u = b − x_G, v = x_cp − x_G: both scaled by the total
            // (> 0), which leaves the angle and saves a division.
            let u = b - xg;
            let (y, x) = if total > 0.0 {
                let v_total = b * (total - from_cell) - xg * total;
                (zg * b * from_cell, zg * zg * total + u * v_total)
            } else {
                // No load: x_cp = b, no margin from the cell.
                (0.0, zg * zg + u * u)
            };
            let front_margin = trig::atan2(y, x);
            LoadCellCheck {
                measured_n: reading,
                predicted_n: predicted,
                residual_n: residual,
                front_margin_from_load_cell_rad: front_margin,
                payload_estimate_kg: payload_estimated.then_some(payload_kg),
                mismatch: !payload_estimated
                    && libm::fabs(residual) > self.config.mismatch_tolerance_n,
            }
        });

        out.t_ns = s.t_ns;
        out.payload_kg = payload_kg;
        out.load = load;
        out.reactions = reactions;
        out.phase = phase;
        out.support = support;
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::cg::{BoomModel, MassModel};
    use crate::geometry::Geometry;
    use crate::machine::{LoadCell, Tyres};
    use approx::assert_abs_diff_eq;

    /// A plausible 2.7 t / 4 m class machine (not the fitted reference file).
    pub(crate) fn machine() -> Machine {
        Machine {
            geometry: Geometry::reference(),
            mass: MassModel {
                chassis_mass_kg: 2100.0,
                chassis_cg_m: Point3::new(0.55, -0.07, 0.62),
                chassis_gyration_m: 0.7,
                boom: BoomModel {
                    pivot_m: Point3::new(-0.35, 0.0, 1.25),
                    angle_gain: 1.0,
                    angle_offset_rad: 0.0,
                    base_mass_kg: 150.0,
                    base_cg_along_m: 1.3,
                    base_cg_normal_m: 0.0,
                    moving_mass_kg: 450.0,
                    moving_cg_along_m: 2.4,
                    moving_cg_normal_m: 0.0,
                    tip_along_m: 3.3,
                    tip_normal_m: -0.1,
                    load_centre_from_tip_m: Vector3::new(0.5, -0.092, -0.3),
                    max_extension_m: 1.24,
                    min_angle_rad: -10f64.to_radians(),
                    max_angle_rad: 62f64.to_radians(),
                },
                max_payload_kg: 1600.0,
            },
            tyres: Tyres::default(),
            load_cell: LoadCell {
                gain: 0.4,
                offset_n: 0.0,
                cutoff_n: 2600.0,
            },
        }
    }

    fn monitor(axle: AxleMode) -> Monitor {
        let m = machine();
        Monitor::new(
            m,
            MonitorConfig::for_machine(&m, axle, ReactionModel::Platform).unwrap(),
        )
        .unwrap()
    }

    fn level(t_ns: u64, payload: f64) -> Sample {
        Sample::at_rest(t_ns, Attitude::default(), 0.2, 0.5, payload)
    }

    #[test]
    fn level_ground_assessment_is_consistent() {
        let mut mon = monitor(AxleMode::Stops);
        let a = mon
            .step(&Sample::at_rest(0, Attitude::default(), -0.17, 0.0, 0.0))
            .unwrap();
        assert_abs_diff_eq!(a.reactions.total_n(), a.mass.weight_n(), epsilon = 1e-6);
        assert_eq!(a.phase, Phase::PhaseI);
        assert!(a
            .sides()
            .iter()
            .filter(|s| s.present)
            .all(|s| s.plane_angle_rad > 0.0));
        assert!(!a.side(Side::Rear).present);
        // CG right of the centre line: the right side is critical.
        assert_eq!(a.critical, Side::Right);
        assert_abs_diff_eq!(a.indices.si, 100.0 * (1.0 - 0.0), epsilon = 1e-9);
    }

    #[test]
    fn bad_inputs_are_errors_never_an_answer() {
        let mut mon = monitor(AxleMode::Stops);
        let mut s = level(0, 0.0);
        s.attitude.roll_rad = f64::NAN;
        assert_eq!(
            mon.step(&s),
            Err(KernelError::NonFinite { input: Input::Roll })
        );
        let mut s = level(0, 0.0);
        s.attitude.pitch_rad = 1.2;
        assert!(matches!(
            mon.step(&s),
            Err(KernelError::OutOfRange {
                input: Input::Pitch,
                ..
            })
        ));
        let mut s = level(0, 0.0);
        s.boom_extension_m = 3.0;
        assert!(matches!(
            mon.step(&s),
            Err(KernelError::OutOfRange {
                input: Input::BoomExtension,
                ..
            })
        ));
        let mut s = level(0, 0.0);
        s.payload_kg = None;
        assert!(mon.step(&s).is_err());
        mon.step(&level(10, 0.0)).unwrap();
        assert_eq!(
            mon.step(&level(5, 0.0)),
            Err(KernelError::TimeWentBackwards {
                previous_ns: 10,
                now_ns: 5
            })
        );
    }

    #[test]
    fn load_cell_estimates_an_unknown_payload_and_flags_a_mismatch() {
        let mut mon = monitor(AxleMode::Stops);
        let truth = mon.step(&level(0, 900.0)).unwrap();
        let reading = mon.load_cell().reading_n(truth.reactions.rear_axle_n);
        // Unknown payload: recovered from the cell.
        let mut s = level(1, 0.0);
        s.payload_kg = None;
        s.rear_axle_load_n = Some(reading);
        let est = mon.step(&s).unwrap();
        assert_abs_diff_eq!(est.payload_kg, 900.0, epsilon = 1e-6);
        assert_eq!(
            est.load_cell.unwrap().payload_estimate_kg,
            Some(est.payload_kg)
        );
        // Known payload, consistent reading: small residual, the cell's frontal margin equals
        // the pyramid's (force in the x–z plane up to the CG's small lateral offset).
        let mut s = level(2, 900.0);
        s.rear_axle_load_n = Some(reading);
        let ok = mon.step(&s).unwrap();
        let lc = ok.load_cell.unwrap();
        assert_abs_diff_eq!(lc.residual_n, 0.0, epsilon = 1e-6);
        assert!(!lc.mismatch);
        let front = ok.side(Side::Front).plane_angle_rad;
        assert_abs_diff_eq!(lc.front_margin_from_load_cell_rad, front, epsilon = 0.01);
        // Wrong attachment: the axle carries 3 kN less than predicted.
        let mut s = level(3, 900.0);
        s.rear_axle_load_n = Some(reading - 0.4 * 3000.0);
        let bad = mon.step(&s).unwrap().load_cell.unwrap();
        assert_abs_diff_eq!(bad.residual_n, -3000.0, epsilon = 1e-6);
        assert!(bad.mismatch);
        assert!(bad.front_margin_from_load_cell_rad < lc.front_margin_from_load_cell_rad);
    }

    /// Random tilted, accelerated samples with a load-cell reading, payload known.
    fn varied_samples(n: usize) -> impl Iterator<Item = Sample> {
        let mut next = crate::xorshift::uniform(0x9E37_79B9_7F4A_7C15);
        (0..n).map(move |k| {
            let att = Attitude {
                pitch_rad: 0.3 * (next() - 0.5),
                roll_rad: 0.5 * (next() - 0.5),
            };
            let mut s = Sample::at_rest(
                k as u64,
                att,
                -0.17 + 1.2 * next(),
                1.24 * next(),
                1600.0 * next(),
            );
            s.accel_mps2 = Vector3::new(4.0 * (next() - 0.5), 2.0 * (next() - 0.5), 0.0);
            s.roll_rate_rad_s = 0.4 * (next() - 0.5);
            s.rear_axle_load_n = Some(-2_000.0 + 22_000.0 * next());
            s
        })
    }

    #[test]
    fn the_load_cell_margin_is_the_difference_of_its_two_angles() {
        // The margin is computed as one atan2 of arguments scaled by the total reaction;
        // from its definition it is atan2(b − x_G, z_G) − atan2(x_cp − x_G, z_G) with
        // x_cp = b·(1 − R_cell/total).
        for axle in [AxleMode::Free, AxleMode::Stops, AxleMode::Locked] {
            let mut mon = monitor(axle);
            let (mut checked, mut negative) = (0, 0);
            for s in varied_samples(2000) {
                let Ok(a) = mon.step(&s) else { continue };
                let lc = a.load_cell.unwrap();
                let b = mon.geometry().wheelbase_m;
                let total = a.reactions.total_n();
                let from_cell = mon.load_cell().reaction_n(lc.measured_n);
                let x_cp = b * (1.0 - from_cell / total);
                let (xg, zg) = (a.mass.cg_m.x, a.mass.cg_m.z);
                let want = libm::atan2(b - xg, zg) - libm::atan2(x_cp - xg, zg);
                assert_abs_diff_eq!(lc.front_margin_from_load_cell_rad, want, epsilon = 1e-12);
                checked += 1;
                negative += usize::from(want < 0.0);
            }
            assert!(checked > 1500 && negative > 50, "{checked} {negative}");
        }
    }

    #[test]
    fn si_and_the_critical_rate_match_their_public_definitions() {
        // The monitor's SI comes from 2E and I_axis with one division; the public
        // `critical_roll_rate` and `stability_index` are the reference.
        use crate::indices::{critical_roll_rate, stability_index};
        let mut mon = monitor(AxleMode::Stops);
        let mut between = 0;
        for s in varied_samples(4000) {
            let Ok(a) = mon.step(&s) else { continue };
            let (l, r) = (a.pyramid.side(Side::Left), a.pyramid.side(Side::Right));
            let face = match (l, r) {
                (Some(l), Some(r)) if l.plane_angle_rad < r.plane_angle_rad => l,
                (_, Some(r)) => r,
                (Some(l), None) => l,
                (None, None) => unreachable!("every support here has two lateral sides"),
            };
            let sign = if face.side == Side::Left { -1.0 } else { 1.0 };
            let rate = critical_roll_rate(
                a.mass.mass_kg,
                &a.mass.inertia_kgm2,
                a.load.force_n.norm(),
                face,
            );
            let si = stability_index(
                sign * s.attitude.roll_rad,
                a.indices.critical_roll_rad,
                sign * s.roll_rate_rad_s,
                rate,
            );
            assert_abs_diff_eq!(
                a.indices.critical_roll_rate_rad_s,
                rate,
                epsilon = 1e-12 * rate.max(1.0)
            );
            assert_abs_diff_eq!(a.indices.si, si, epsilon = 1e-9);
            between += usize::from(a.indices.si > 1.0 && a.indices.si < 99.0);
        }
        assert!(between > 500, "{between}");
    }

    #[test]
    fn stops_without_a_sensor_infer_phase_ii_past_v1() {
        let mut mon = monitor(AxleMode::Stops);
        let heading = 90f64.to_radians() + (0.628f64 / 1.75).atan();
        let mut phases = [false; 2];
        for k in 0..90 {
            let att = Attitude::from_platform((k as f64 * 0.5).to_radians(), heading);
            let s = Sample::at_rest(k, att, -0.17, 0.0, 0.0);
            let a = mon.step(&s).unwrap();
            match a.phase {
                Phase::PhaseI => {
                    phases[0] = true;
                    assert_eq!(a.polygon.len(), 3);
                }
                Phase::PhaseII => {
                    phases[1] = true;
                    // V2 = FR–RR governs the right side.
                    let right = a.side(Side::Right);
                    let ends = [right.ends.0, right.ends.1];
                    assert!(
                        ends.contains(&ContactId::FrontRight)
                            && ends.contains(&ContactId::RearRight)
                    );
                }
                _ => {}
            }
        }
        assert_eq!(phases, [true, true]);
    }

    #[test]
    fn a_lifted_tyre_leaves_the_polygon_of_the_other_three() {
        // Locked axle, tilted: one tyre lifts before the machine tips. The support is then
        // the triangle of the other three, whatever the previous cycle's support was.
        let mut mon = monitor(AxleMode::Locked);
        let level = Sample::at_rest(0, Attitude::default(), -0.17, 0.0, 0.0);
        let four = mon.step(&level).unwrap();
        assert_eq!(
            four.polygon.ids(),
            mon.geometry().four_wheel_polygon(0.0).ids()
        );
        assert_eq!(four.pyramid.faces().len(), 4);
        let mut lifted_seen = 0;
        for k in 1..80 {
            // Tilted about a diagonal: the diagonal tyre pair shares the load last.
            let att = Attitude::from_platform((k as f64 * 0.5).to_radians(), 0.9);
            let a = mon.step(&Sample::at_rest(k, att, -0.17, 0.0, 0.0)).unwrap();
            let lifted: Vec<_> = (0..4).filter(|j| a.reactions.lifted[*j]).collect();
            let want = match lifted.as_slice() {
                [j] => {
                    lifted_seen += 1;
                    mon.geometry()
                        .four_wheel_polygon(0.0)
                        .retain(|id| id != WHEELS[*j])
                        .unwrap()
                }
                _ => mon.geometry().four_wheel_polygon(0.0),
            };
            assert_eq!(a.polygon, want, "roll {k}·0.5°");
            assert_eq!(a.pyramid.faces().len(), want.len());
            let direct = Pyramid::new(&want, &a.mass.cg_m, &a.load).unwrap();
            assert_eq!(a.pyramid, direct);
        }
        assert!(lifted_seen > 5, "{lifted_seen}");
        // Back to level: four tyres again.
        let a = mon
            .step(&Sample::at_rest(100, Attitude::default(), -0.17, 0.0, 0.0))
            .unwrap();
        assert_eq!(a.polygon, four.polygon);
    }

    #[test]
    fn measured_axle_angle_selects_the_phase() {
        let mut mon = monitor(AxleMode::Stops);
        let mut s = level(0, 0.0);
        s.axle_angle_rad = Some(2f64.to_radians());
        assert_eq!(mon.step(&s).unwrap().phase, Phase::PhaseI);
        s.t_ns = 1;
        s.axle_angle_rad = Some(7f64.to_radians());
        let a = mon.step(&s).unwrap();
        assert!(matches!(a.phase, Phase::AtStop | Phase::PhaseII));
        assert!(matches!(a.support, Support::FourWheel { .. }));
        assert_eq!(
            monitor(AxleMode::Locked)
                .step(&level(0, 0.0))
                .unwrap()
                .phase,
            Phase::Locked
        );
    }

    #[test]
    fn the_same_sample_gives_bit_identical_assessments() {
        let mut s = Sample::at_rest(
            7,
            Attitude {
                pitch_rad: 0.05,
                roll_rad: -0.08,
            },
            0.4,
            1.0,
            1200.0,
        );
        s.roll_rate_rad_s = 0.03;
        s.accel_mps2 = Vector3::new(-1.5, 0.4, 0.0);
        s.rear_axle_load_n = Some(3000.0);
        let a = monitor(AxleMode::Stops).step(&s).unwrap();
        let b = monitor(AxleMode::Stops).step(&s).unwrap();
        for (x, y) in a.sides().iter().zip(b.sides().iter()) {
            assert_eq!(x.plane_angle_rad.to_bits(), y.plane_angle_rad.to_bits());
            assert_eq!(x.force_angle_rad.to_bits(), y.force_angle_rad.to_bits());
        }
        for (x, y) in a.reactions.normal_n.iter().zip(b.reactions.normal_n.iter()) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert_eq!(a.indices.si.to_bits(), b.indices.si.to_bits());
    }

    /// A monitor reuses what its last assessment holds of an unchanged support (polygon,
    /// the faces' edges): over samples that change the support back and forth (free pivot,
    /// either stop, lifted tyres, the odd error), every assessment equals a fresh monitor's.
    #[test]
    fn a_running_monitor_matches_a_fresh_one_on_every_sample() {
        for axle in [AxleMode::Stops, AxleMode::Locked] {
            let mut running = monitor(axle);
            let mut next = crate::xorshift::uniform(0x2545_F491_4F6C_DD1D);
            let (mut ok, mut errors, mut supports) = (0, 0, [0; 3]);
            for k in 0..3000 {
                let att = Attitude {
                    pitch_rad: 0.3 * (next() - 0.5),
                    roll_rad: 0.6 * (next() - 0.5),
                };
                let mut s =
                    Sample::at_rest(k, att, 1.2 * next() - 0.17, 1.2 * next(), 1600.0 * next());
                s.accel_mps2 = Vector3::new(4.0 * (next() - 0.5), 3.0 * (next() - 0.5), 0.0);
                if k % 97 == 0 {
                    s.boom_angle_rad = f64::NAN;
                }
                let got = running.step(&s);
                let want = monitor(axle).step(&s);
                assert_eq!(got, want, "sample {k}");
                match got {
                    Ok(a) => {
                        ok += 1;
                        supports[a.pyramid.faces().len() - 2] += 1;
                    }
                    Err(_) => errors += 1,
                }
            }
            assert!(ok > 2500 && errors > 25, "{ok} {errors}");
            // Triangles and rectangles both met, over and over.
            assert!(supports[1] > 50 && supports[2] > 50, "{supports:?}");
        }
    }

    #[test]
    fn si_falls_with_roll_rate_towards_the_critical_side() {
        let mut mon = monitor(AxleMode::Free);
        let heading = 90f64.to_radians() + (0.628f64 / 1.75).atan();
        let att = Attitude::from_platform(10f64.to_radians(), heading);
        let mut s = Sample::at_rest(0, att, 0.9, 1.2, 0.0);
        let still = mon.step(&s).unwrap();
        assert_eq!(still.critical, Side::Right);
        assert!(still.indices.si > 0.0 && still.indices.si < 100.0);
        s.t_ns = 1;
        s.roll_rate_rad_s = 0.5 * still.indices.critical_roll_rate_rad_s;
        let rolling = mon.step(&s).unwrap();
        assert_abs_diff_eq!(rolling.indices.si, still.indices.si * 0.75, epsilon = 1e-9);
        s.t_ns = 2;
        s.roll_rate_rad_s = -0.5;
        assert_abs_diff_eq!(
            mon.step(&s).unwrap().indices.si,
            still.indices.si,
            epsilon = 1e-12
        );
    }
}
