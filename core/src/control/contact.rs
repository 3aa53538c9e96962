//! Contact as a force controller one would run on a real arm handles it: the force sensor
//! filtered and tared, touch-down guarded, contact detected with hysteresis, a lost contact
//! searched for within bounds, and the contact stiffness along the normal learned online.
//!
//! The paper has none of this: its force row asks for the normal speed (Ḟd − k·e_F)/kf with
//! a fixed kf, so the discrete loop gain k·T·K_true/kf diverges past 2 on a surface 25×
//! stiffer than kf at 100 Hz (controller.md section 11), and touch-down hits at whatever
//! speed that law asks. Here ([`ContactState::normal_speed`]):
//! - **approach**: towards the surface at `approach_speed` while the tool is more than the
//!   set-point's `surface_margin` above where the surface is expected (the path lies on
//!   it), then at `contact_speed` (faster, up to 8×, once a slowly rising force shows a
//!   soft surface; with the servos' stiffness known, as fast as a halt keeps the press
//!   under 2·Fd, up to 16×), never deeper than `max_search_depth` past the margin;
//! - **contact** when the pressing force (filtered, tared) crosses `contact_force`: the
//!   force law with the learned stiffness K̂, so the loop gain is k·T·K_true/K̂ ≈ k·T on any
//!   surface; K̂ starts from the secant of the touch-down (the force over the depth
//!   commanded since the force first rose) and follows a recursive least-squares fit of
//!   Δf against the commanded normal displacement, with forgetting, inside its bounds;
//! - **the surface as the presses find it** (learned mode, a quiet sensor): a fit of the
//!   TCP's height on where it is along the surface and how hard it presses gives the
//!   surface's slope against the expected one, fed forward along the normal as the path
//!   moves, and the contact's compliance, whose inverse replaces K̂ once known;
//! - **lost** when the force stays below half of `contact_force` for `LOST_TICKS` ticks:
//!   the tool searches along the normal at `contact_speed` no deeper than
//!   `max_search_depth` past where it lost contact, then holds ([`ContactEvent::Vanished`]).
//!
//! The tare takes `tare_samples` readings in free space and subtracts their mean from every
//! later reading; a free-space reading beyond `max_free_force` refuses to press
//! ([`ContactEvent::SensorLoaded`]). Everything is `Copy` and fixed-size: real-time safe.

use crate::codes::wire_enum;
use crate::control::settings::ControllerSettings;
pub use crate::control::settings::{StiffnessMode, TouchDown};
use nalgebra::{Matrix4, Vector2, Vector3, Vector4};

wire_enum! {
    /// Where the tool is in meeting the surface ([`crate::control::contact`]).
    pub enum Phase {
        /// No force asked for (or not controlling): no touch-down in progress.
        Free = 0 => "free",
        /// Moving towards the surface, not yet touching (or holding on a touch read above
        /// the surface's margin until its dwell confirms it).
        Approach = 1 => "approach",
        /// Touching: the force law runs.
        Contact = 2 => "contact",
        /// Contact was lost while pressing: searching along the normal.
        Lost = 3 => "lost",
    }
}

/// What the contact machine says beyond the normal speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactEvent {
    /// Nothing to report.
    None,
    /// Contact began this tick.
    Touched,
    /// The approach stopped this tick: a first reading above the contact force (a second
    /// one confirms the touch). The caller may take the servos' lag back now
    /// ([`ContactState::shift_height_reference`]).
    Halted,
    /// Contact was lost this tick (the search begins).
    Lost,
    /// No surface within `max_search_depth`: hold.
    Vanished,
    /// The tare found force in free space beyond `max_free_force`: refuse to press.
    SensorLoaded,
    /// A tare finished.
    Tared,
}

/// Ticks below the release force before contact counts as lost.
const LOST_TICKS: u32 = 3;
/// Commanded normal displacement per tick below which a tick teaches the estimator
/// nothing, m.
const MIN_EXCITATION: f64 = 1e-7;
/// Tangential distance that is one unit of the surface fit's regressor, m.
const SURFACE_SCALE: f64 = 0.01;
/// Height that is one unit of the surface fit's measurement, m: about the scatter of one
/// tick's height (the fit weighs each tick as that noisy).
const HEIGHT_SCALE: f64 = 1e-5;
/// The surface fit's prior covariance, in its units (std 1 cm of offset, slope 1).
const SURFACE_PRIOR: f64 = 1e6;
/// Steepest slope of the true surface against the expected one the feed-forward follows.
const MAX_SLOPE: f64 = 0.18;
/// How long the press stays in the target's band before the surface fit is used, s.
const SURFACE_SETTLE_TIME: f64 = 0.1;
/// The fit's stiffness is used where the tare saw less noise than this share of the
/// commanded force.
const QUIET_NOISE_SHARE: f64 = 0.02;
/// The surface fit forgets e-fold in this long, s.
const SURFACE_MEMORY: f64 = 2.0;
/// The learned stiffness falls at most e-fold in this long, s.
const STIFFNESS_FALL_TIME: f64 = 0.05;
/// Inside the margin, once a quiet sensor shows the force rising slowly (a soft surface),
/// the touch may speed up until one period adds this share of the contact force...
const TOUCH_STEP_SHARE: f64 = 0.1;
/// ...up to this many times `contact_speed` (and never faster than `approach_speed`)...
const TOUCH_SPEEDUP_MAX: f64 = 8.0;
/// ...growing at most this factor a tick: the secant under a delay of d periods reads the
/// force of d ticks ago against the depth of now, low by the speed's growth over d ticks.
const TOUCH_SPEEDUP_RATE: f64 = 1.25;
/// With the tool's mass known, the approach's acceleration keeps the tool's inertia on the
/// sensor under this share of the contact force: below the force the touch-down's secant
/// counts from (a fifth of it), so a speed change never reads as a rise.
const APPROACH_INERTIA_SHARE: f64 = 0.1;
/// The touch's design peak with the servos' stiffness known, a share of the commanded force
/// ([`ContactState::set_arm_stiffness`]).
const TOUCH_PEAK_SHARE: f64 = 2.0;
/// With the servos' stiffness known, the touch goes at its bound up to this many times
/// `contact_speed` (6.4 mm/s at 0.4 mm/s) at a period of [`TOUCH_IMPACT_PERIOD`] or longer:
/// the bound knows the servos' stiffness, not the arm's inertia on them (soft servos at
/// 7.8 mm/s pressed 5.1 N, at 15.6 mm/s 23.5 N)...
const TOUCH_BOUND_SPEEDUP_MAX: f64 = 16.0;
/// ...and at a shorter period proportionally less, never below [`TOUCH_SPEEDUP_MAX`]: the
/// arm's momentum meets the surface as an impact, and a reading averaged over a shorter
/// period sees more of it (a rigid tool under 2e4 N·m/rad servos read 43 N over the 1 ms
/// period it touched in at 6.4 mm/s, 21 N at 3.2 mm/s; at 10 ms and 5.4 mm/s it read 7.5 N).
const TOUCH_IMPACT_PERIOD: f64 = 0.01;
/// With the tool's stiffness and the arm's inertia known
/// ([`ContactState::set_touch_dynamics`]): what meets the surface first (the tip's inertia
/// along the normal, or the arm's through a rigid tool) stops within a period, and a period-mean reading of
/// that impact, m·v/T, stays under this share of the commanded force (a rigid tool under
/// 2e4 N·m/rad servos, 6.6 kg at the TCP, read 21 N over the 1 ms period it touched in at
/// 3.2 mm/s: m·v/T = 21 N)...
const TOUCH_IMPACT_SHARE: f64 = 1.0;
/// ...and the arm's run-on into the tool's spring after the halt ([`touch_press_per_speed`]:
/// the arm on the servos and the spring, ringing undamped about the halted set-point) under
/// this share of it: the press comes on top of what the force loop presses by then (with
/// the share at 1 the 1 kHz circle's touch overshot 103–131%, at ½ 10%).
const TOUCH_RUN_ON_SHARE: f64 = 0.5;
/// The longest a tare waits for a tool that is not accelerating, s.
const TARE_WAIT_MAX: f64 = 1.0;
/// Ticks the stiffness estimate compares over: the force change across the window against
/// the depth commanded across it. A delay of d periods between a command and the force it
/// makes (transport, a filter, the servo) misattributes d/W of the pairing; one tick's
/// pair with d = 1 is all misattribution (the force has not moved yet: K̂ → 0).
const ESTIMATE_WINDOW: usize = 8;

/// The largest force a touch at 1 m/s presses through a tool of stiffness `k_tool` (N/m)
/// on an arm of inertia `arm_inertia` (kg) at the TCP held by servos of `arm_stiffness`
/// (N/m) to a set-point that goes on at the touch's speed for `halt` s and then stops,
/// N per m/s (the press is linear in the speed). The arm meets the spring moving with its
/// set-point; the two springs in parallel on its mass ring at ω = √((K_a + k)/M) about a
/// rest that moves with the set-point at r = K_a/(K_a + k) of its speed, so the spring's
/// compression is `r·v·t + (1 − r)·(v/ω)·sin ωt` until the halt and rings about `r·v·t_h`
/// after it, at most `r·v·t_h + (v/ω)·√((1 − r)² + r² + 2r(1 − r)·cos ωt_h)`. With no
/// inertia it is the halt's overtravel through both springs, `k·r·t_h`; with a halt long
/// after the ring's period the ring is spent before it and the overtravel remains.
fn touch_press_per_speed(k_tool: f64, arm_stiffness: f64, arm_inertia: f64, halt: f64) -> f64 {
    let r = arm_stiffness / (arm_stiffness + k_tool);
    let omega = ((arm_stiffness + k_tool) / arm_inertia).sqrt();
    let ring = ((1.0 - r).powi(2) + r * r + 2.0 * r * (1.0 - r) * (omega * halt).cos()).max(0.0).sqrt();
    k_tool * (r * halt + ring / omega)
}

/// The contact machine's state: filter, tare, phase, stiffness estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactState {
    phase: Phase,
    filtered: Vector3<f64>,
    /// The last reading as it came, N, base frame: the touch is seen on it a filter's lag
    /// sooner (on a stiff surface the force climbs a newton a tick, and the filter's
    /// 10 ms hold that much back ten times over).
    raw: Vector3<f64>,
    primed: bool,
    bias: Vector3<f64>,
    tare_sum: Vector3<f64>,
    /// Σ‖reading‖² of the tare in progress, N².
    tare_sum_squares: f64,
    /// The sensor's noise as the last tare saw it: the readings' RMS spread, N.
    noise: f64,
    /// Readings still to take for a tare in progress (0: none).
    tare_left: u32,
    tare_taken: u32,
    /// The tool's own inertia on the sensor this tick, N ([`Self::set_tool_inertia`]), and
    /// how long the tare in progress has waited for a still tool, s.
    tool_inertia: f64,
    tare_waited: f64,
    stiffness: f64,
    /// RLS covariance of the stiffness estimate, (N/m)²/m²·… (scalar).
    covariance: f64,
    /// The surface as the presses found it: height above the expected surface (m) at the
    /// TCP's position along it, `a + bᵀs`, `s` in two tangent directions of the normal from
    /// `surface_origin`, scaled by [`SURFACE_SCALE`]; `(a, b·scale)`.
    surface_fit: Vector4<f64>,
    /// RLS covariance of `surface_fit`.
    surface_covariance: Matrix4<f64>,
    /// The pressing force when the fit started, N (the compliance term's zero).
    surface_force: f64,
    /// Where the fit's tangential coordinates start (the TCP at the touch), base frame, m.
    surface_origin: Vector3<f64>,
    /// The slope's feed-forward in this tick's speed, m/s (into free space positive).
    slope_feed: f64,
    /// The surface fit runs (since the touch).
    surface_fitting: bool,
    /// How long the press has stayed in the target's band since the fit started, s (it
    /// stops counting once past [`SURFACE_SETTLE_TIME`]).
    surface_in_band: f64,
    /// Normal displacement commanded last tick, into the surface, m.
    last_into: f64,
    /// Depth commanded into the surface since the estimate's window began, m.
    commanded_depth: f64,
    /// The last `ESTIMATE_WINDOW + 1` pressing forces (N) and commanded depths (m), a ring.
    window_force: [f64; ESTIMATE_WINDOW + 1],
    window_depth: [f64; ESTIMATE_WINDOW + 1],
    /// Readings in the window (0 when it starts over), and where the next one goes.
    window_len: usize,
    window_at: usize,
    /// Depth commanded into the surface since the force first rose above the noise floor.
    secant_depth: f64,
    /// The pressing force when that count began, N: the secant's other end (`NaN`: not
    /// counting).
    secant_force: f64,
    /// The force step of the tick the count began on over the depth commanded in it, N/m:
    /// a lower bound of the stiffness (the tool may have touched late in that tick), the
    /// touch-down's estimate when the force jumps past the contact force in one tick.
    secant_floor: f64,
    /// Seconds since that count began (the approach's ticks and the dwell's).
    secant_time: f64,
    /// The reading halfway through the dwell (N) and the dwell's seconds then (`NaN`: not
    /// yet): the tool holds still from there, so the force's rate to the dwell's end is the
    /// surface moving against it (a tilted surface under a sliding tool), not depth.
    dwell_mid_force: f64,
    dwell_mid_time: f64,
    /// The pressing force of the last tick as read (unfiltered, tared), N.
    last_pressing: f64,
    low_ticks: u32,
    /// Height above the expected surface where contact was lost, m.
    lost_at: f64,
    /// Dwell time left at the touch, s.
    dwell_left: f64,
    /// ∫(pressing − target) dt since pressing began, N·s (the force loop's integral).
    force_integral: f64,
    /// What this tick added to it, N·s.
    integral_step: f64,
    /// The force crossed `contact_force` last tick: the tool holds still and waits for a
    /// second reading to confirm (a noise spike in free space is not a touch).
    pending: bool,
    /// The touch's speed inside the margin (or the search's) last tick, m/s (0: none yet,
    /// the next starts at `contact_speed`; [`Self::touch_speed`]).
    touch_speed: f64,
    /// The stiffest the arm can meet a surface along the normal, N/m, and the periods a halt
    /// takes ([`Self::set_arm_stiffness`]; `NaN`: unknown).
    arm_stiffness: f64,
    halt_periods: u32,
    /// The arm's inertia at the TCP along the normal, kg, the tool's stiffness along it,
    /// N/m, and its tip's inertia along it, kg ([`Self::set_touch_dynamics`]; `NaN` and 0:
    /// unknown).
    arm_inertia: f64,
    tool_stiffness: f64,
    tip_inertia: f64,
    /// The approach's (or search's) speed along its height reference last tick, m/s (into
    /// free space positive): the next one changes from it within the tool's acceleration.
    feed: f64,
    /// The height the approach or search should be at now, m (`NaN`: not yet started):
    /// the speed closes the loop on it, so the tool holds its line along the normal even
    /// while the arm swings (a velocity alone drifts with the step's curvature).
    height_ref: f64,
    /// The touch in its dwell was read above the margin the surface is known within: not
    /// the surface until the dwell confirms it ([`Self::phase`] says `approach` meanwhile).
    confirming_above_margin: bool,
    /// A halt's reading fell away within the surface's margin since the approach (or the
    /// search) began: the tool bounced off the surface, and [`Self::feels_nothing`] is
    /// false until the touch is confirmed or lost.
    halt_fell_away: bool,
}

/// The normal speed a tick asks for and the stiffness it uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalCommand {
    /// Along the normal (into free space positive), m/s.
    pub speed: f64,
    /// Stiffness the force row divides by, N/m.
    pub stiffness: f64,
    /// What happened.
    pub event: ContactEvent,
}

impl ContactState {
    /// Free, untared, the stiffness at its prior `settings.stiffness`.
    pub fn new(settings: &ControllerSettings) -> Self {
        ContactState {
            phase: Phase::Free,
            filtered: Vector3::zeros(),
            raw: Vector3::zeros(),
            primed: false,
            bias: Vector3::zeros(),
            tare_sum: Vector3::zeros(),
            tare_sum_squares: 0.0,
            noise: 0.0,
            tare_left: 0,
            tool_inertia: 0.0,
            confirming_above_margin: false,
            halt_fell_away: false,
            tare_waited: 0.0,
            tare_taken: 0,
            stiffness: settings.stiffness,
            covariance: 1.0,
            surface_fit: Vector4::zeros(),
            surface_covariance: Matrix4::identity() * SURFACE_PRIOR,
            surface_force: 0.0,
            surface_origin: Vector3::zeros(),
            slope_feed: 0.0,
            surface_fitting: false,
            surface_in_band: 0.0,
            last_into: 0.0,
            commanded_depth: 0.0,
            window_force: [0.0; ESTIMATE_WINDOW + 1],
            window_depth: [0.0; ESTIMATE_WINDOW + 1],
            window_len: 0,
            window_at: 0,
            secant_depth: 0.0,
            secant_force: f64::NAN,
            secant_floor: f64::NAN,
            secant_time: 0.0,
            dwell_mid_force: f64::NAN,
            dwell_mid_time: f64::NAN,
            last_pressing: 0.0,
            low_ticks: 0,
            lost_at: 0.0,
            dwell_left: 0.0,
            force_integral: 0.0,
            integral_step: 0.0,
            pending: false,
            touch_speed: 0.0,
            arm_stiffness: f64::NAN,
            halt_periods: 1,
            arm_inertia: f64::NAN,
            tool_stiffness: 0.0,
            tip_inertia: f64::NAN,
            feed: 0.0,
            height_ref: f64::NAN,
        }
    }

    /// This tick's bound on how stiff a surface can push back along the normal, N/m (the
    /// joint servos' compliance at the TCP, from the robot's `servo_stiffness`), and how many
    /// periods a halt takes from the touch (the tick that reads it and the state's delay).
    /// The touch inside the margin then goes at the speed whose overtravel in those periods
    /// (and half the period the reading averages) peaks at 2 × the commanded force Fd (the
    /// touch-down's limit), `(2·Fd − f_c)/(K·(periods + ½)·T)`, within
    /// `contact_speed`..16 × `contact_speed` (8× at 1 kHz: the impact's reading,
    /// [`TOUCH_IMPACT_PERIOD`]): on servos of 2e4 N·m/rad (an iiwa under
    /// MuJoCo, 1.1e5 N/m at the TCP by this bound) 5.4 mm/s at 100 Hz, instead of the rigid
    /// table's 0.4 mm/s, which took 25 s over the last centimetre. K is the stiffest the
    /// arm can meet a surface with (the tip held), so a real touch peaks lower: on the
    /// engine's matrix the point press of 5 N peaked at 5.1–5.3 N on the sprung tools,
    /// 6.2 N on 1e5 N/m and 7.5 N on the rigid tool. It also bounds the stiffness estimate
    /// ([`Self::stiffness_ceiling`]).
    pub fn set_arm_stiffness(&mut self, stiffness: f64, halt_periods: usize) {
        self.arm_stiffness = stiffness;
        self.halt_periods = halt_periods.max(1) as u32;
    }

    /// This tick's inertia of the arm at the TCP along the normal, kg (the URDF's link
    /// inertias and `joint_armature`, every joint free: what the tool's spring pushes
    /// against). With it, the tool's `tool_stiffness` and the servos' stiffness
    /// ([`Self::set_arm_stiffness`]) the touch's speed is bounded by what meets the surface,
    /// not by a cap on `contact_speed`: the period's impact of the tip's mass (the arm's
    /// with a rigid tool) under [`TOUCH_IMPACT_SHARE`] of the commanded force, and the arm's
    /// run-on into the tool's spring under [`TOUCH_RUN_ON_SHARE`] of it.
    ///
    /// `tool_stiffness` is the tool's along the normal, N/m (`inf`: rigid there; 0:
    /// unknown): its spring's, `tool_stiffness`, over the square of the cosine between its
    /// axis and the normal (the tool gives only along its axis; a planar arm presses with
    /// the tool at whatever angle its posture holds it, 48° on the planar line's start).
    /// `tip_inertia` is the tool's mass as the surface meets it along the normal, kg: its
    /// `tool_mass` over the same cosine squared (the tip moves only along its axis, so
    /// stopping its normal motion stops the motion along the axis that carries it; at most
    /// the arm's inertia and the tool's). A 50 g tip at 63° to the normal (the planar line's
    /// 2e3 N/m tool) met the table as 0.25 kg: at the 20 mm/s its mass alone allowed it read
    /// 7.4 N over the period it touched in and bounced off three times.
    pub fn set_touch_dynamics(&mut self, arm_inertia: f64, tool_stiffness: f64, tip_inertia: f64) {
        self.arm_inertia = arm_inertia;
        self.tool_stiffness = tool_stiffness;
        self.tip_inertia = tip_inertia;
    }

    /// The phase. A touch read above the surface's margin is `approach` until its dwell
    /// confirms it (the tool's own swing reads as a touch there and falls away).
    pub fn phase(&self) -> Phase {
        if self.phase == Phase::Contact && self.confirming_above_margin {
            Phase::Approach
        } else {
            self.phase
        }
    }

    /// The surface's slope against the expected one as the presses found it (two tangent
    /// directions), and the normal speed fed forward for it this tick, m/s.
    pub fn surface_slope(&self) -> (f64, f64, f64) {
        let scale = HEIGHT_SCALE / SURFACE_SCALE;
        (self.surface_fit.y * scale, self.surface_fit.z * scale, self.slope_feed)
    }

    /// The stiffness the force row uses now, N/m.
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// True while the path along the surface should wait: approaching, halted on a first
    /// reading, dwelling at the touch, or searching for a lost surface.
    pub fn holds_path(&self) -> bool {
        match self.phase {
            Phase::Approach | Phase::Lost => true,
            Phase::Contact => self.settling_touch(),
            Phase::Free => false,
        }
    }

    /// True while the tool is believed free and the force has not begun to rise (above the
    /// noise floor, [`normal_speed`](Self::normal_speed)'s secant): a servo lag read now is
    /// the free motion's alone, with no contact deflection in it.
    ///
    /// Never while searching for a lost contact: the surface is where the press just was,
    /// and a press under the release force still deflects the servos. Taken back at the next
    /// halt, that lag unloaded the press again: under MuJoCo at 1 kHz, soft servos
    /// (2e3 N·m/rad) held the first touch's 1.2 N down to 0.25 N (the arm's momentum had
    /// read more than the set-point presses), lost it, searched, and took 78 µm of
    /// set-point back at every halt after, for the whole 60 s (0.2–1.2 N, never 5 N).
    ///
    /// Nor after a halt's reading fell away within the surface's margin: the tool bounced
    /// off the surface, and the lag then is the bounce's (the set-point ran on while the
    /// arm sprang back). Taken back at the next halt, it lifted the set-point off the
    /// surface every time: a rigid tool on MuJoCo's table at 1 kHz rattled on it for 50 s,
    /// 1.3–6.9 N for one tick in five to nine, and never confirmed the touch.
    pub fn feels_nothing(&self) -> bool {
        matches!(self.phase, Phase::Free | Phase::Approach)
            && !self.pending
            && self.secant_force.is_nan()
            && !self.halt_fell_away
    }

    /// Between the first reading over the contact force and the end of the dwell.
    fn settling_touch(&self) -> bool {
        self.pending || self.dwell_left > 0.0
    }

    /// The stiffness along the normal the torque-rate rows should take for motion into the
    /// surface, N/m, after this tick's [`normal_speed`](Self::normal_speed): none off the
    /// surface (searching for a lost one with the stiffness learned on it would forbid the
    /// search itself); the learned K̂ while pressing; and between the first reading over the
    /// contact force and the end of the dwell, where K̂ is still the prior, the touch's own
    /// force step over the depth that made it (`secant_floor`, bounded as K̂ is) when that
    /// is stiffer. Why: on the rigid table (3e6 N/m under the servos) the touch read 23.6 N
    /// with joint 2 at its torque rows' bound, and rows that took 1000 N/m (or nothing)
    /// for the press saw no cheaper way down than a self-motion of 4 rad/s, which pressed
    /// on to 33 N and broke the torque limit.
    pub fn pressing_stiffness(&self, settings: &ControllerSettings) -> f64 {
        let touching = self.phase == Phase::Contact || self.pending;
        if !touching {
            return 0.0;
        }
        if self.settling_touch() && self.secant_floor.is_finite() && self.secant_floor > self.stiffness {
            self.secant_floor.min(self.stiffness_ceiling(settings))
        } else {
            self.stiffness
        }
    }

    /// The tare's bias, N (zero before the first).
    pub fn bias(&self) -> Vector3<f64> {
        self.bias
    }

    /// True while a tare is taking readings.
    pub fn taring(&self) -> bool {
        self.tare_left > 0
    }

    /// The force reading filtered and tared, N.
    pub fn force(&self) -> Vector3<f64> {
        self.filtered - self.bias
    }

    /// Starts a tare: the next `tare_samples` readings, averaged, become the bias.
    pub fn start_tare(&mut self, settings: &ControllerSettings) {
        self.tare_waited = 0.0;
        self.restart_tare_readings(settings);
    }

    /// The tare in progress takes all its readings anew (its wait goes on).
    fn restart_tare_readings(&mut self, settings: &ControllerSettings) {
        self.tare_left = settings.tare_samples.max(1);
        self.tare_taken = 0;
        self.tare_sum = Vector3::zeros();
        self.tare_sum_squares = 0.0;
    }

    /// This tick's force of the tool's own inertia on the sensor, N: the tool's mass times
    /// the TCP's measured acceleration (0 with the mass unknown; NaN: not known yet). A tare
    /// takes no reading while it is over [`APPROACH_INERTIA_SHARE`] of `contact_force`.
    pub fn set_tool_inertia(&mut self, force: f64) {
        self.tool_inertia = force;
    }

    /// A new set-point begins: approach (a press) or free; the estimate keeps what it
    /// learned, the phase starts over. A guarded press starts with a tare when the tool
    /// starts above the margin (surely in free space).
    pub fn begin(&mut self, settings: &ControllerSettings, pressing: bool, in_free_space: bool) {
        self.phase = if pressing { Phase::Approach } else { Phase::Free };
        self.low_ticks = 0;
        self.slope_feed = 0.0;
        self.surface_fitting = false;
        self.secant_depth = 0.0;
        self.secant_force = f64::NAN;
        self.height_ref = f64::NAN;
        self.pending = false;
        self.touch_speed = 0.0;
        self.feed = 0.0;
        self.confirming_above_margin = false;
        self.halt_fell_away = false;
        if pressing && in_free_space && settings.touch_down == TouchDown::Guarded {
            self.start_tare(settings);
        }
    }

    /// Takes one raw reading `raw` (N, base frame) `period` s after the last: the low-pass,
    /// and a tare in progress. Returns `Tared` or `SensorLoaded` when a tare ends.
    pub fn sense(&mut self, settings: &ControllerSettings, raw: &Vector3<f64>, period: f64) -> ContactEvent {
        let tau = settings.force_filter;
        self.raw = *raw;
        if !self.primed || tau <= 0.0 {
            self.filtered = *raw;
            self.primed = true;
        } else {
            let a = 1.0 - (-period / tau).exp();
            self.filtered += (raw - self.filtered) * a;
        }
        if self.tare_left == 0 {
            return ContactEvent::None;
        }
        // A reading under the tool's own inertia is no bias: the tare starts over, and takes
        // its readings from a tool that is not accelerating: the arm's measured acceleration
        // where the plant reports it, not the servos' set-point's. (The planar line's tare,
        // taken in the first 20 ms while its joints stepped to their speed limit, read 0.88 N
        // along the path and 0.15 N along the normal on the 50 g tool, and its press sat
        // 0.15–0.25 N under 1 N for the whole run: the set-point stepped and then moved at
        // constant rate, while the flange accelerated at about 20 m/s² for 30 ms. Judged by
        // the measured arm, it reads [-0.05, 0.01] N.) It waits at most
        // TARE_WAIT_MAX for a still tool (a 1 kg tool on an arm whose posture swings may never
        // be), then takes the readings as they come.
        let loud = !(self.tool_inertia <= APPROACH_INERTIA_SHARE * settings.contact_force);
        if loud && self.tare_waited < TARE_WAIT_MAX {
            self.tare_waited += period;
            self.restart_tare_readings(settings);
            return ContactEvent::None;
        }
        self.tare_sum += raw;
        self.tare_sum_squares += raw.norm_squared();
        self.tare_taken += 1;
        self.tare_left -= 1;
        if self.tare_left > 0 {
            return ContactEvent::None;
        }
        let taken = self.tare_taken.max(1) as f64;
        let mean = self.tare_sum / taken;
        if !(mean.norm() <= settings.max_free_force) {
            return ContactEvent::SensorLoaded;
        }
        // The filter restarts from the tared mean, so the bias leaves no transient.
        self.bias = mean;
        self.noise = (self.tare_sum_squares / taken - mean.norm_squared()).max(0.0).sqrt();
        self.filtered = mean;
        ContactEvent::Tared
    }

    /// The normal speed for this tick. `normal` is the set-point's (into free space),
    /// `tcp` the TCP's measured position (base frame, m; the estimator reads its motion along
    /// the surface), `path_velocity` the set-point's (m/s, base frame; along the expected
    /// surface, the slope the presses found turns it into a normal speed fed forward),
    /// `height` the TCP's height above the expected surface along `normal` (m), `margin` the
    /// set-point's surface margin (m; `None`: unknown), `force_target`/`force_rate` the
    /// commanded pressing force (N) and its rate (N/s), `k` the force gain (1/s),
    /// `max_speed` the bound on any normal speed (m/s), `period` (s).
    #[allow(clippy::too_many_arguments)]
    pub fn normal_speed(
        &mut self,
        settings: &ControllerSettings,
        normal: &Vector3<f64>,
        tcp: &Vector3<f64>,
        path_velocity: &Vector3<f64>,
        height: f64,
        margin: Option<f64>,
        force_target: f64,
        force_rate: f64,
        k: f64,
        max_speed: f64,
        period: f64,
    ) -> NormalCommand {
        let pressing = -normal.dot(&self.force());
        self.learn(settings, pressing, period);
        // The ceiling moves with the posture: an estimate held from ticks ago is kept under
        // this tick's too (estimated only at its sites, the rigid tool's circle pressed
        // 10.2 N off its target instead of 5.0 N).
        self.stiffness = self.stiffness.min(self.stiffness_ceiling(settings));
        let mut event = ContactEvent::None;
        // Paper eq. 15–16 corrected (controller.md section 3): (Ḟd − k·e_F)/kf along the
        // normal; pressing above the target moves the tool away (into free space, positive).
        let error = pressing - force_target;
        let ki = settings.force_integral_gain;
        let pressing_now =
            self.phase == Phase::Contact && self.dwell_left <= 0.0 && settings.touch_down == TouchDown::Guarded;
        if pressing_now && ki > 0.0 {
            // Integrating only near the target (conditional integration): the ramp from the
            // touch to the target is the proportional part's, and integrating it would
            // overshoot; a steady drift's error is small and is the integral's. Anti-windup:
            // its part never asks more than the proportional part of a whole target's error.
            let band = (0.2 * force_target.abs()).max(settings.contact_force);
            self.integral_step = 0.0;
            if error.abs() < band {
                let bound = k * force_target.abs().max(settings.contact_force) / ki;
                let before = self.force_integral;
                self.force_integral = (self.force_integral + error * period).clamp(-bound, bound);
                self.integral_step = self.force_integral - before;
            }
        } else {
            self.force_integral = 0.0;
            self.integral_step = 0.0;
        }
        let integral = ki * self.force_integral;
        let force_law = |kf: f64| ((k * error + integral - force_rate) / kf).clamp(-max_speed, max_speed);
        let guarded = settings.touch_down == TouchDown::Guarded;
        // Contact is released below half the contact force; the force has "risen" (for the
        // touch-down secant) above a fifth of it.
        // The contact force, at most half the commanded one (a light press must be seen).
        let threshold = settings.contact_force.min(0.5 * force_target.abs()).max(1e-3);
        let floor = 0.5 * threshold;
        // Risen means above the noise too (twice the spread the tare saw): the depth counted
        // from a noise excursion is free-space motion, and the secant it gives is too soft
        // (the force law's gain k·K/K̂ then slams the tool in).
        let risen = (0.2 * threshold).max(2.0 * self.noise);
        // Where the tare found the sensor quiet, the touch is seen on the reading as it came
        // (a filter's lag sooner) and the secant counts from it, so it starts where the
        // force really began to rise. A noisy reading stays filtered: one tick's noise over
        // one tick's depth (0.3 N over 0.8 µm) is a secant of 4e5 N/m.
        let quiet = self.noise < QUIET_NOISE_SHARE * force_target.abs();
        let read = if quiet { -normal.dot(&(self.raw - self.bias)) } else { pressing };
        let felt = pressing >= threshold || read >= threshold;
        if matches!(self.phase, Phase::Approach | Phase::Lost) {
            if read > risen {
                // The depth commanded since the force rose: the touch-down secant's base. The
                // tick it rose on only marks the start (its depth made that force).
                if self.secant_force.is_nan() {
                    self.secant_force = read;
                    self.secant_depth = 0.0;
                    self.secant_time = 0.0;
                    self.secant_floor =
                        if self.last_into > 0.0 { (read - self.last_pressing) / self.last_into } else { f64::NAN };
                } else {
                    self.secant_depth += self.last_into;
                    self.secant_time += period;
                }
            } else {
                self.secant_depth = 0.0;
                self.secant_force = f64::NAN;
            }
        }
        let speed = match self.phase {
            _ if !guarded => force_law(self.stiffness),
            Phase::Free => force_law(self.stiffness),
            // A first reading above the contact force: hold still and look again.
            Phase::Approach | Phase::Lost if felt && !self.pending => {
                self.pending = self.tare_left == 0;
                if self.pending {
                    event = ContactEvent::Halted;
                }
                self.follow_height(0.0, height, k, max_speed, period)
            }
            // No touch is believed while a tare is still taking its readings.
            Phase::Approach | Phase::Lost if felt && self.tare_left == 0 => {
                self.pending = false;
                self.halt_fell_away = false;
                self.phase = Phase::Contact;
                self.surface_fitting = false;
                self.low_ticks = 0;
                self.height_ref = f64::NAN;
                self.dwell_left = settings.contact_dwell;
                self.confirming_above_margin = self.dwell_left > 0.0 && margin.is_some_and(|m| height > m);
                self.dwell_mid_force = f64::NAN;
                self.dwell_mid_time = f64::NAN;
                event = ContactEvent::Touched;
                if self.dwell_left > 0.0 {
                    self.follow_height(0.0, height, k, max_speed, period)
                } else {
                    self.learn_secant(settings, pressing, read, quiet);
                    force_law(self.stiffness)
                }
            }
            Phase::Contact if self.dwell_left > 0.0 => {
                // Holding still at the touch; at its end the secant of the settled force
                // over the depth commanded since the force rose. A force that falls away
                // meanwhile is a lost contact like any other (its secant would be noise).
                self.dwell_left -= period;
                self.secant_time += period;
                let dwelt = settings.contact_dwell - self.dwell_left;
                if self.dwell_mid_force.is_nan() && dwelt >= 0.5 * settings.contact_dwell {
                    self.dwell_mid_force = read;
                    self.dwell_mid_time = dwelt;
                }
                // Lost only when the reading as it came is low too: the filtered force lags a
                // touch that stepped past the contact force in one tick (the planar line on the
                // rigid table: 0.55 N read, the 10 ms filter still under the release force three
                // ticks on), and a search step of 0.8 µm into the table then pressed 3.8 N.
                self.low_ticks = if pressing.max(read) < floor { self.low_ticks + 1 } else { 0 };
                if self.low_ticks >= LOST_TICKS {
                    self.dwell_left = 0.0;
                    event = ContactEvent::Lost;
                    // A touch that fell away before it was confirmed, above the margin the
                    // surface is known within, was not the surface (the tool's own inertia on
                    // the sensor, a light brush): approach again, down to the margin at the
                    // approach's speed. Searched for as a lost surface, at the touch's speed
                    // from where it was read, the 1 kHz engine's 1 kg tool (a reading of 2.2 N
                    // 3.5 cm above the surface while the posture decelerated) reached the
                    // surface 3 s later, and the planar line's 50 g tool (1.5 N, 4.6 cm above,
                    // its joints at their speed limit) gave up the search at
                    // max_search_depth and never touched.
                    if margin.is_some_and(|m| height > m) {
                        self.lose_contact(height, Phase::Approach);
                        self.follow_height(0.0, height, k, max_speed, period)
                    } else {
                        self.lose_contact(height, Phase::Lost);
                        -settings.contact_speed
                    }
                } else if self.dwell_left > 0.0 {
                    self.follow_height(0.0, height, k, max_speed, period)
                } else {
                    self.confirming_above_margin = false;
                    // Still in contact (above the release force, or the dwell would have lost
                    // it): a touch that halted just over the contact force may settle just
                    // under it, and skipping the secant there left the prior (1000 N/m on
                    // 1e5 N/m: the force law's first step overshot 157%).
                    if pressing >= floor {
                        self.learn_secant(settings, pressing, read, quiet);
                    } else if self.arm_stiffness.is_finite() {
                        // No secant (the arm sprang back off the touch: soft servos under
                        // the arm's own inertia): the stiffest the arm can meet the surface,
                        // where it is known, keeps the force law's first steps from slamming
                        // the tool in (the prior, 1000 N/m, on 6e3 N/m pressed 16.6 N).
                        self.stiffness = self.stiffness.max(self.stiffness_ceiling(settings));
                    }
                    self.height_ref = f64::NAN;
                    force_law(self.stiffness)
                }
            }
            Phase::Approach => {
                self.halt_fell_away |= self.pending && margin.is_none_or(|m| height <= m);
                self.pending = false;
                let limit = margin.unwrap_or(0.0) + settings.max_search_depth;
                let accel = Self::approach_acceleration(settings, threshold);
                let feed = match margin {
                    _ if height < -limit => {
                        event = ContactEvent::Vanished;
                        0.0
                    }
                    // Fast down to the margin, never past it within one tick, braking in time
                    // for it where the acceleration is bounded.
                    Some(m) if height > m => -settings
                        .approach_speed
                        .min((height - m) / period)
                        .min(settings.contact_speed + (2.0 * accel * (height - m)).sqrt())
                        .max(settings.contact_speed),
                    // Inside the margin only with the sensor tared: a touch during the tare
                    // would be taken for its bias.
                    _ if self.tare_left > 0 => 0.0,
                    _ => -self.touch_speed(settings, read, threshold, force_target, quiet, period),
                };
                let feed = self.accelerate(feed, accel, period);
                self.follow_height(feed, height, k, max_speed, period)
            }
            Phase::Contact => {
                self.low_ticks = if pressing.max(read) < floor { self.low_ticks + 1 } else { 0 };
                if self.low_ticks >= LOST_TICKS {
                    self.lose_contact(height, Phase::Lost);
                    event = ContactEvent::Lost;
                    -settings.contact_speed
                } else {
                    // The fit starts with the press: the press-in's force teaches it the
                    // compliance (and keeps its growing depth from reading as a slope).
                    // Learned mode only: the fixed mode (the paper's reproduction) keeps the
                    // paper's force row.
                    let learning = guarded && settings.stiffness_mode == StiffnessMode::Learned;
                    if learning && !self.surface_fitting {
                        self.surface_fitting = true;
                        self.surface_in_band = 0.0;
                        let compliance = 1.0 / (self.stiffness * HEIGHT_SCALE);
                        self.surface_fit = Vector4::new(height / HEIGHT_SCALE, 0.0, 0.0, compliance);
                        self.surface_covariance = Matrix4::identity() * SURFACE_PRIOR;
                        self.surface_force = pressing;
                        self.surface_origin = *tcp;
                    }
                    if self.surface_fitting && pressing >= threshold {
                        self.fit_surface(normal, tcp, height, pressing, period);
                        // The fit's stiffness and slope take over once the press has stayed in
                        // the target's band for SURFACE_SETTLE_TIME (the touch-down keeps its
                        // secant and its own normal speed) and only where the sensor is quiet:
                        // noise in the force biases a fit of height on force (towards no
                        // compliance, a stiff K̂, and a slope that explains the noise).
                        self.surface_in_band = if error.abs() < 0.2 * force_target.abs() {
                            self.surface_in_band + period
                        } else if self.surface_in_band < SURFACE_SETTLE_TIME {
                            0.0
                        } else {
                            self.surface_in_band
                        };
                        if quiet && self.surface_in_band >= SURFACE_SETTLE_TIME {
                            if let Some(stiffness) = self.fitted_stiffness() {
                                self.stiffness =
                                    stiffness.clamp(settings.stiffness_min, self.stiffness_ceiling(settings));
                            }
                            self.slope_feed = self.slope_speed(normal, path_velocity);
                        }
                    }
                    (force_law(self.stiffness) + self.slope_feed).clamp(-max_speed, max_speed)
                }
            }
            Phase::Lost => {
                self.halt_fell_away |= self.pending;
                self.pending = false;
                if height < self.lost_at - settings.max_search_depth {
                    event = ContactEvent::Vanished;
                    0.0
                } else {
                    let feed = -self.touch_speed(settings, read, threshold, force_target, quiet, period);
                    let feed = self.accelerate(feed, Self::approach_acceleration(settings, threshold), period);
                    self.follow_height(feed, height, k, max_speed, period)
                }
            }
        };
        // The depth into the surface the presses found: the slope's feed-forward follows it
        // and presses nothing (counted, the stiffness fit read it as a soft surface).
        let feed = if self.phase == Phase::Contact { self.slope_feed } else { 0.0 };
        self.last_into = (-(speed - feed) * period).max(-1.0);
        self.last_pressing = read;
        NormalCommand { speed, stiffness: self.stiffness, event }
    }

    /// The tick's command moved the tool along the normal `shortfall` m/s faster (away from
    /// the surface) than [`normal_speed`](Self::normal_speed) asked: a limit held the press
    /// back. The estimates pair the force with the motion the arm was commanded, not the
    /// one the force law wished for (that pairing made the stiffness collapse under a
    /// torque limit, and the force law then asked for its full speed).
    pub fn executed(&mut self, shortfall: f64, period: f64) {
        if shortfall.is_finite() {
            self.last_into -= shortfall * period;
        }
    }

    /// The tool's height moved by `shift` m (into free space positive) beyond what this
    /// tick's speed asked: the caller took the servos' lag back at a halt. The approach's
    /// height reference moves with it (else it would press the lag back in); the estimates'
    /// depths do not: the arm's free pose still lagged the set-point when the secant's count
    /// began, so the set-point's motion since then, lag taken back, is the pose's.
    pub fn shift_height_reference(&mut self, shift: f64) {
        if self.height_ref.is_finite() && shift.is_finite() {
            self.height_ref += shift;
        }
    }

    /// Takes back what this tick added to the force loop's integral: the tick's command did
    /// not do what the rows asked (a torque or joint limit held the press back), and
    /// integrating an error the arm may not remove only winds the integral up.
    pub fn hold_integral(&mut self) {
        self.force_integral -= self.integral_step;
        self.integral_step = 0.0;
    }

    /// Two tangent directions of `normal` (unit): across it and their cross product.
    fn tangents(normal: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let across = if normal.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let t1 = normal.cross(&across).normalize();
        (t1, normal.cross(&t1))
    }

    /// One RLS step of the TCP's `height` (m above the expected surface) against where it
    /// is along the surface and how hard it presses: `height = a + bᵀs − c·(f − f₀)`, the
    /// surface's offset `a`, its slope `b` and the contact's compliance `c = 1/K`. Sliding
    /// teaches the slope, the force's changes the compliance; in height, not in increments,
    /// the two stay apart (a fit of increments Δf = K·Δx + gᵀΔs was tried: the slide and the
    /// normal motion were nearly collinear and K̂ ran away under delay, lag and noise).
    fn fit_surface(&mut self, normal: &Vector3<f64>, tcp: &Vector3<f64>, height: f64, pressing: f64, period: f64) {
        let (t1, t2) = Self::tangents(normal);
        let along = tcp - self.surface_origin;
        let x = Vector4::new(
            1.0,
            t1.dot(&along) / SURFACE_SCALE,
            t2.dot(&along) / SURFACE_SCALE,
            -(pressing - self.surface_force),
        );
        let lambda = (-period / SURFACE_MEMORY).exp();
        let px = self.surface_covariance * x;
        let gain = px / (lambda + x.dot(&px));
        let fit = self.surface_fit + gain * (height / HEIGHT_SCALE - self.surface_fit.dot(&x));
        let mut covariance = (self.surface_covariance - gain * px.transpose()) / lambda;
        covariance = (covariance + covariance.transpose()) * 0.5;
        let largest = covariance.diagonal().max();
        if largest > SURFACE_PRIOR {
            covariance *= SURFACE_PRIOR / largest;
        }
        if fit.iter().all(|v| v.is_finite()) && covariance.iter().all(|v| v.is_finite()) {
            self.surface_fit = fit;
            self.surface_covariance = covariance;
        }
    }

    /// The stiffness the surface fit's compliance says, once it is known to a quarter.
    fn fitted_stiffness(&self) -> Option<f64> {
        let c = self.surface_fit.w;
        let spread = self.surface_covariance[(3, 3)].max(0.0).sqrt();
        (c > 0.0 && spread < 0.25 * c).then(|| 1.0 / (c * HEIGHT_SCALE))
    }

    /// The normal speed (into free space positive, m/s) that follows the fitted slope at
    /// `path_velocity`, the slope bounded by [`MAX_SLOPE`]; zero while the fit cannot tell
    /// it from no slope (within two standard deviations: a flat surface feeds nothing).
    fn slope_speed(&self, normal: &Vector3<f64>, path_velocity: &Vector3<f64>) -> f64 {
        let (t1, t2) = Self::tangents(normal);
        let unit = HEIGHT_SCALE / SURFACE_SCALE;
        let mut slope = Vector2::new(self.surface_fit.y, self.surface_fit.z) * unit;
        let steep = slope.norm();
        if steep > MAX_SLOPE {
            slope *= MAX_SLOPE / steep;
        }
        let along = Vector2::new(t1.dot(path_velocity), t2.dot(path_velocity));
        let feed = slope.dot(&along);
        let p = self.surface_covariance.fixed_view::<2, 2>(1, 1);
        let spread = (along.dot(&(p * along)).max(0.0)).sqrt() * unit;
        if feed.abs() > 2.0 * spread {
            feed
        } else {
            0.0
        }
    }

    /// The speed towards the surface inside the margin (and searching), m/s, from this
    /// tick's reading `read` (N, pressing), the contact force `threshold` (N) and whether
    /// the tare found the sensor `quiet`. `contact_speed` is slow enough for the stiffest
    /// surface (a rigid table under the servos, 3e6 N/m: one period at v presses K·v·T,
    /// 12 N at 0.4 mm/s and 100 Hz) and costs time on a soft one: 1000 N/m takes 1 mm of
    /// depth to press 1 N, 2.5 s at 0.4 mm/s. Once the force has risen over more than a
    /// tick on a quiet sensor, its secant K̂ says how soft the surface is, and the touch
    /// speeds up until a period adds [`TOUCH_STEP_SHARE`] of the contact force,
    /// `(share·threshold)/(K̂·T)`, bounded by [`TOUCH_SPEEDUP_MAX`]·`contact_speed` and
    /// `approach_speed`, growing by at most [`TOUCH_SPEEDUP_RATE`] a tick. A surface
    /// stiffer than share·threshold/(contact_speed·T) (25,000 N/m at 1 N, 0.4 mm/s, 100 Hz)
    /// keeps `contact_speed`; a rise slower than `stiffness_min` (a drifting sensor, not a
    /// surface) too; and a noisy sensor (its secant over a tick is noise over µm).
    fn touch_speed(
        &mut self,
        settings: &ControllerSettings,
        read: f64,
        threshold: f64,
        force_target: f64,
        quiet: bool,
        period: f64,
    ) -> f64 {
        // The force read at a tick is the period's, so the touch runs on half a period past
        // it besides the halt's own periods; the rise in that time may take the press to
        // TOUCH_PEAK_SHARE of the commanded force.
        let fd = force_target.abs();
        let rise = TOUCH_PEAK_SHARE * fd - threshold;
        let halt = (self.halt_periods as f64 + 0.5) * period;
        let cap =
            |times: f64| (times * settings.contact_speed).min(settings.approach_speed).max(settings.contact_speed);
        // The servos' bound: the halt's overtravel through the servos alone (the stiffest a
        // surface can push back), never faster than TOUCH_BOUND_SPEEDUP_MAX × contact_speed
        // (less at a shorter period): it knows the servos' stiffness, not the arm's inertia
        // on them, and soft servos (2e3 N·m/rad) let the arm run on past a halt: 15.6 mm/s
        // pressed 23.5 N where 7.8 mm/s pressed 5.1 N. Safe on every tool of the engine's
        // matrix.
        let servo_bound = rise / (self.arm_stiffness * halt);
        let capped = if servo_bound.is_finite() && servo_bound > 0.0 {
            let times = (TOUCH_BOUND_SPEEDUP_MAX * period / TOUCH_IMPACT_PERIOD)
                .clamp(TOUCH_SPEEDUP_MAX, TOUCH_BOUND_SPEEDUP_MAX);
            servo_bound.clamp(settings.contact_speed, cap(times))
        } else {
            settings.contact_speed
        };
        let k_tool = self.tool_stiffness;
        let known = k_tool > 0.0 && self.arm_inertia.is_finite() && self.arm_inertia > 0.0;
        let slow = if known && servo_bound.is_finite() && servo_bound > 0.0 {
            // With the tool and the arm's inertia known, what meets the surface bounds the
            // touch: the overtravel through the servos and the tool in series...
            let overtravel = rise / (self.pushed_stiffness() * halt);
            // ...what meets the surface first, stopped within the period: its impact, m·v/T
            // (the tip's mass, or the arm's through a rigid tool)...
            let hitting = if k_tool.is_finite() { self.tip_inertia } else { self.arm_inertia + settings.tool_mass };
            let impact = if hitting > 0.0 { TOUCH_IMPACT_SHARE * fd * period / hitting } else { f64::INFINITY };
            // ...and the arm's run-on into the tool's spring (with a rigid tool the impact
            // has taken its momentum). The run-on's model has no damping, so it never
            // holds the touch below the servos' bound, which was safe without it (on the
            // 1e5 N/m tool at 100 Hz it asked 2.7 mm/s where 5.4 mm/s peaked at 6.2 N).
            let run_on = if k_tool.is_finite() {
                (TOUCH_RUN_ON_SHARE * fd / touch_press_per_speed(k_tool, self.arm_stiffness, self.arm_inertia, halt))
                    .max(capped)
            } else {
                f64::INFINITY
            };
            overtravel.min(impact).min(run_on).clamp(settings.contact_speed, settings.approach_speed)
        } else {
            capped
        };
        let fast = cap(TOUCH_SPEEDUP_MAX).max(slow);
        let rising = quiet && self.secant_force.is_finite() && self.secant_depth > MIN_EXCITATION && read < threshold;
        // The secant since the rise began, or the first tick's step where that is stiffer (a
        // lower bound of the stiffness: the tool may have touched late in that tick). NaN
        // (no rise) fails the test below, as does a rise slower than `stiffness_min`.
        let stiffness =
            if rising { self.secant_floor.max((read - self.secant_force) / self.secant_depth) } else { f64::NAN };
        let target = if stiffness >= settings.stiffness_min {
            (TOUCH_STEP_SHARE * threshold / (stiffness * period)).clamp(slow, fast)
        } else {
            slow
        };
        self.touch_speed = target.min(self.touch_speed.max(slow) * TOUCH_SPEEDUP_RATE);
        self.touch_speed
    }

    /// The stiffest the estimate may read, N/m: `stiffness_max`, and where the servos'
    /// stiffness is known the stiffest the arm can meet a surface with
    /// ([`Self::set_arm_stiffness`]): no surface pushes back harder than the servos let the
    /// arm be pushed (sliding on a rigid tool read 5.4e5 N/m on about 6e4). Every estimate
    /// (the secant, the least-squares fit, the surface fit) is bounded by it.
    fn stiffness_ceiling(&self, settings: &ControllerSettings) -> f64 {
        if self.arm_stiffness.is_finite() {
            settings.stiffness_max.min(self.pushed_stiffness().max(settings.stiffness_min))
        } else {
            settings.stiffness_max
        }
    }

    /// The stiffest a surface can push back at the TCP, N/m: through the servos'
    /// (`arm_stiffness`) and the tool's spring along the normal (when known) in series. A
    /// fast touch's secant reads the arm's run-on into the spring as stiffness (the 1 kHz
    /// circle on a 2e4 N/m tool read 1.1e5, the servos' bound, on 1.7e4: the force loop
    /// then took 1.7 s to climb from 2.3 to 5 N).
    fn pushed_stiffness(&self) -> f64 {
        if self.tool_stiffness > 0.0 {
            1.0 / (1.0 / self.arm_stiffness + 1.0 / self.tool_stiffness)
        } else {
            self.arm_stiffness
        }
    }

    /// The approach's largest acceleration along the normal, m/s²: the tool's inertia on the
    /// sensor, m·a, under [`APPROACH_INERTIA_SHARE`] of the contact force `threshold` (N);
    /// unbounded with the tool's mass unknown. Why: a 50 g tool started at 5 cm/s in one
    /// 1 kHz tick reads 2.5 N on the sensor, a 1 kg one at 100 Hz 5 N, and both were taken
    /// for a touch in free space.
    fn approach_acceleration(settings: &ControllerSettings, threshold: f64) -> f64 {
        if settings.tool_mass > 0.0 {
            APPROACH_INERTIA_SHARE * threshold / settings.tool_mass
        } else {
            f64::INFINITY
        }
    }

    /// `feed` (m/s) reached from last tick's within `accel` (m/s²) over `period`, and kept.
    fn accelerate(&mut self, feed: f64, accel: f64, period: f64) -> f64 {
        let step = accel * period;
        self.feed = if step.is_finite() { self.feed + (feed - self.feed).clamp(-step, step) } else { feed };
        self.feed
    }

    /// Contact is lost at `height`: the estimates of the press start over and the machine
    /// goes on in `resume`, [`Phase::Lost`] (the search begins there) or [`Phase::Approach`]
    /// (a touch that was not the surface).
    fn lose_contact(&mut self, height: f64, resume: Phase) {
        self.phase = resume;
        self.confirming_above_margin = false;
        self.halt_fell_away = false;
        self.lost_at = height;
        self.slope_feed = 0.0;
        self.surface_fitting = false;
        self.secant_depth = 0.0;
        self.secant_force = f64::NAN;
        self.height_ref = f64::NAN;
        self.touch_speed = 0.0;
    }

    /// The speed that moves the height reference at `feed` m/s and closes the loop on it
    /// with gain `k`.
    fn follow_height(&mut self, feed: f64, height: f64, k: f64, max_speed: f64, period: f64) -> f64 {
        if !self.height_ref.is_finite() {
            self.height_ref = height;
        }
        let speed = (feed + k * (self.height_ref - height)).clamp(-max_speed, max_speed);
        self.height_ref += feed * period;
        speed
    }

    /// The touch-down secant: the force over the depth commanded since it first rose.
    fn learn_secant(&mut self, settings: &ControllerSettings, pressing: f64, read: f64, quiet: bool) {
        // Between the force where the count began and the settled one: a spring's secant
        // whatever the force was when it began (above the noise, it may be well above zero).
        let mut rise = pressing - self.secant_force;
        // Less what the surface's own motion against the tool pressed over the count: the
        // dwell's second half holds still (the servos have settled), so its force rate is
        // that motion's. The iiwa circle touching a surface tilted 3° while it slides: the
        // force climbed 23 N/s through the dwell, the secant read it as depth, 2e5 N/m on
        // 1e4, and the force law pressed on to 12.5 N. A quiet sensor only: two ticks of a
        // noisy one (0.3 N) are a rate of 15 N/s.
        let since_mid = settings.contact_dwell - self.dwell_left - self.dwell_mid_time;
        if quiet && self.dwell_mid_force.is_finite() && since_mid > 0.0 {
            let rate = (read - self.dwell_mid_force) / since_mid;
            rise -= rate * self.secant_time;
        }
        // Over (nearly) no depth the rise is not the spring's: the halt holds still, and a
        // force that grows meanwhile came from the slide (the iiwa circle on a rigid table:
        // 1.4 N over 0.01 µm, 1e7 N/m, a force law gone slow and a lost contact).
        let estimate = if self.secant_depth > MIN_EXCITATION && rise > 2.0 * self.noise && rise > 0.0 {
            rise / self.secant_depth
        } else {
            self.secant_floor
        };
        if settings.stiffness_mode == StiffnessMode::Learned && estimate.is_finite() && estimate > 0.0 {
            self.stiffness = estimate.clamp(settings.stiffness_min, self.stiffness_ceiling(settings));
            self.covariance = 1.0;
        }
    }

    /// One recursive least-squares step of Δf = K·Δx over the last `ESTIMATE_WINDOW`
    /// ticks (Δx the depth commanded across them, less the slope's feed-forward), while in
    /// contact and moving enough to be informative.
    fn learn(&mut self, settings: &ControllerSettings, pressing: f64, period: f64) {
        if settings.stiffness_mode != StiffnessMode::Learned || self.phase != Phase::Contact || self.dwell_left > 0.0 {
            self.window_len = 0;
            return;
        }
        if self.window_len > 0 {
            self.commanded_depth += self.last_into;
        } else {
            self.commanded_depth = 0.0;
        }
        let oldest = (self.window_at + 1) % (ESTIMATE_WINDOW + 1);
        let (f_then, x_then) = (self.window_force[oldest], self.window_depth[oldest]);
        self.window_force[self.window_at] = pressing;
        self.window_depth[self.window_at] = self.commanded_depth;
        self.window_at = oldest;
        self.window_len = (self.window_len + 1).min(ESTIMATE_WINDOW + 1);
        if self.window_len <= ESTIMATE_WINDOW {
            return;
        }
        let dx = self.commanded_depth - x_then;
        let w = ESTIMATE_WINDOW as f64;
        // Informative only while the commanded motion dominates what the force does: at
        // least half the contact speed along the normal (the tool's tangential motion and the
        // step's curvature move it along the normal too, uncommanded, at a fraction of that).
        // (Under a noisy sensor the force law answers noise with motion, and windows of that
        // motion pair the noise with the motion it caused: a fit biased stiff, 1000 N/m read
        // 8.5e3 after 10 s of 0.3 N. Learning only while the error stands out of the noise
        // was tried: the planar line, 1 N under 0.5 N of noise, then never learned at all.)
        if dx.abs() < w * (0.5 * settings.contact_speed * period).max(MIN_EXCITATION)
            || pressing <= 0.0
            || f_then <= 0.0
        {
            return;
        }
        let df = pressing - f_then;
        // Normalised regressor: the covariance stays O(1) whatever the scale of Δx.
        let x = dx / (w * MIN_EXCITATION);
        let y = df / (w * MIN_EXCITATION);
        let lambda = settings.stiffness_forgetting;
        let gain = self.covariance * x / (lambda + x * x * self.covariance);
        let estimate = self.stiffness + gain * (y - self.stiffness * x);
        self.covariance = ((self.covariance - gain * x * self.covariance) / lambda).clamp(1e-12, 1e6);
        if estimate.is_finite() {
            // Falling at most e-fold in STIFFNESS_FALL_TIME: an estimate too low is the
            // dangerous side (the force law's gain k·K/K̂ grows with it), so one bad window
            // cannot collapse it; rising is never limited.
            let floor = self.stiffness * (-period / STIFFNESS_FALL_TIME).exp();
            self.stiffness = estimate.max(floor).clamp(settings.stiffness_min, self.stiffness_ceiling(settings));
        }
    }
}
