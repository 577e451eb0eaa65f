//! Random designs for sensitivity studies: Saltelli's scheme on a scrambled
//! Sobol' sequence, Latin hypercube sampling and Morris trajectories.
//!
//! A design is a list of points in the unit hypercube `[0, 1]^d`, one
//! coordinate per design parameter, mapped onto each parameter's range
//! ([`DesignRange::value`]). Every point is a pure function of the design's
//! description (method, samples, seed, levels, ranges) and of its index, so
//! designs are identical across runs, thread counts and platforms: only
//! integer arithmetic, IEEE `+ − × ÷` and the deterministic [`exp`]/[`ln`]
//! below (a port of fdlibm, not the platform's libm) are used.
//!
//! # Methods and the meaning of a point's metadata
//!
//! * **Sobol'** (`method = "sobol"`, `samples = N`, N a power of two):
//!   Saltelli's scheme. A Sobol' sequence of dimension 2d (Joe–Kuo
//!   direction numbers, `new-joe-kuo-6.21201`, with a hash-based Owen
//!   scramble seeded by `seed`, one independent scramble per dimension) gives
//!   two N×d matrices: A (dimensions 0..d) and B (dimensions d..2d), row j
//!   being sequence point j. AB_i is A with column i taken from B. The design
//!   has N·(d+2) points, grouped by base sample: for sample j, the points
//!   `j·(d+2) + 0` = A_j, `j·(d+2) + 1 + i` = AB_i,j for i in 0..d, and
//!   `j·(d+2) + d + 1` = B_j (SALib's layout without second-order terms).
//!   [`DesignPoint::sample`] is j; [`DesignBlock`] is `A`, `B` or `AB(i)`,
//!   i the index of the parameter in [`Design::ranges`].
//!   Coordinates are cell midpoints `(k + 0.5)/2^32`, so never 0 or 1.
//! * **LHS** (`method = "lhs"`): N points; in each dimension the N strata
//!   `[s/N, (s+1)/N)` are each hit exactly once (a seeded random permutation
//!   per dimension), the point uniform within its stratum. `sample` is the
//!   point's index; the block is `Lhs`.
//! * **Morris** (`method = "morris"`, `samples = r` trajectories, `levels = p`,
//!   p even): each trajectory has d+1 points on the grid `{0, 1/(p−1), …, 1}`.
//!   Point 0 is a random grid point; point k (k = 1..d) is point k−1 with one
//!   factor moved by ±Δ, Δ = p/(2(p−1)) (p/2 grid levels), each factor once,
//!   in a random order; a factor whose start level is below p/2 moves up,
//!   else down, so every level is equally likely at every point. Point
//!   `t·(d+1) + k` is step k of trajectory t: `sample` is t; the block is
//!   `Morris { step: k, param, delta }` with `param` the factor moved to
//!   reach this point (None at step 0) and `delta` the signed move ±Δ in
//!   unit coordinates, so the elementary effect of `param` in trajectory t
//!   is (y_k − y_{k−1}) / delta (in unit coordinates of the range).

use std::fmt;

/// How a range maps the unit interval.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// `min + u·(max − min)`.
    Linear,
    /// `exp(ln min + u·(ln max − ln min))`; needs min > 0.
    Log,
}

impl Scale {
    /// The name used in sweep files.
    pub fn name(self) -> &'static str {
        match self {
            Scale::Linear => "linear",
            Scale::Log => "log",
        }
    }
}

/// The range of one design parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignRange {
    /// The parameter (a scalar of `PARAM_SPECS`, not `gear`).
    pub name: String,
    /// Lower end, in the parameter's unit.
    pub min: f64,
    /// Upper end, in the parameter's unit (> min).
    pub max: f64,
    /// Mapping from the unit interval.
    pub scale: Scale,
}

impl DesignRange {
    /// The parameter value at unit coordinate `u` in [0, 1]: exactly `min`
    /// at 0 and `max` at 1, and always within `[min, max]`.
    pub fn value(&self, u: f64) -> f64 {
        if u <= 0.0 {
            return self.min;
        }
        if u >= 1.0 {
            return self.max;
        }
        let x = match self.scale {
            Scale::Linear => self.min + u * (self.max - self.min),
            Scale::Log => {
                let (a, b) = (ln(self.min), ln(self.max));
                exp(a + u * (b - a))
            }
        };
        // Rounding may step an ulp outside; the domain check relies on this.
        x.clamp(self.min, self.max)
    }
}

/// A design method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DesignMethod {
    /// Saltelli's scheme on a scrambled Sobol' sequence.
    Sobol,
    /// Latin hypercube.
    Lhs,
    /// Morris elementary-effects trajectories.
    Morris,
}

impl DesignMethod {
    /// The name used in sweep files.
    pub fn name(self) -> &'static str {
        match self {
            DesignMethod::Sobol => "sobol",
            DesignMethod::Lhs => "lhs",
            DesignMethod::Morris => "morris",
        }
    }
}

/// The most parameters a Sobol' design takes: the sequence needs 2d
/// dimensions and the table below has [`SOBOL_DIMS`].
pub const MAX_SOBOL_PARAMS: usize = SOBOL_DIMS / 2;
/// The most samples (N, or trajectories r) a design takes.
pub const MAX_DESIGN_SAMPLES: u64 = 1 << 30;
/// The most samples × parameters of an LHS or Morris design, whose
/// permutations and trajectories are stored (4 to 6 bytes a cell).
pub const MAX_STORED_CELLS: u64 = 10_000_000;
/// The most Morris levels.
pub const MAX_MORRIS_LEVELS: u32 = 1 << 15;

/// A random design: what the `[design]` table says.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    /// The method.
    pub method: DesignMethod,
    /// Base samples N (sobol, lhs) or trajectories r (morris).
    pub samples: u64,
    /// Seed of the scrambles, permutations and trajectories.
    pub seed: u64,
    /// Grid levels p (morris only; 4 by default).
    pub levels: u32,
    /// The parameters, in file order, with their ranges.
    pub ranges: Vec<DesignRange>,
}

impl Design {
    /// Number of points: N·(d+2) (sobol), N (lhs), r·(d+1) (morris); None
    /// on overflow.
    pub fn runs(&self) -> Option<u64> {
        let d = self.ranges.len() as u64;
        match self.method {
            DesignMethod::Sobol => self.samples.checked_mul(d + 2),
            DesignMethod::Lhs => Some(self.samples),
            DesignMethod::Morris => self.samples.checked_mul(d + 1),
        }
    }

    /// The design parameters' names, in order.
    pub fn parameter_names(&self) -> Vec<&str> {
        self.ranges.iter().map(|r| r.name.as_str()).collect()
    }

    /// Check the description itself (not the parameters' domains): one
    /// message per problem, naming the setting.
    pub fn check(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        let d = self.ranges.len();
        if d == 0 {
            out.push(("ranges", "a design needs at least one range".to_string()));
        }
        if self.samples == 0 || self.samples > MAX_DESIGN_SAMPLES {
            out.push((
                "samples",
                format!(
                    "expected an integer from 1 to {MAX_DESIGN_SAMPLES}, got {}",
                    self.samples
                ),
            ));
        }
        match self.method {
            DesignMethod::Sobol => {
                if self.samples > 0 && !self.samples.is_power_of_two() {
                    let lo = 1u64 << (63 - self.samples.leading_zeros());
                    out.push((
                        "samples",
                        format!(
                            "sobol needs a power of two (the balance of a Sobol' sequence \
                             holds for 2^k points), got {}: use {} or {}",
                            self.samples,
                            lo,
                            lo * 2
                        ),
                    ));
                }
                if d > MAX_SOBOL_PARAMS {
                    out.push((
                        "ranges",
                        format!("sobol takes at most {MAX_SOBOL_PARAMS} parameters, got {d}"),
                    ));
                }
            }
            DesignMethod::Lhs => {
                if self.samples.saturating_mul(d as u64) > MAX_STORED_CELLS {
                    out.push((
                        "samples",
                        format!(
                            "lhs takes at most {MAX_STORED_CELLS} samples × parameters, got {} \
                             × {d}",
                            self.samples
                        ),
                    ));
                }
            }
            DesignMethod::Morris => {
                if self.levels < 2
                    || !self.levels.is_multiple_of(2)
                    || self.levels > MAX_MORRIS_LEVELS
                {
                    out.push((
                        "levels",
                        format!(
                            "expected an even integer from 2 to {MAX_MORRIS_LEVELS} (with odd \
                             levels the step p/(2(p-1)) leaves the grid), got {}",
                            self.levels
                        ),
                    ));
                }
                if d > usize::from(u16::MAX) {
                    out.push(("ranges", "too many parameters".to_string()));
                }
                if self.samples.saturating_mul(d as u64) > MAX_STORED_CELLS {
                    out.push((
                        "samples",
                        format!(
                            "morris takes at most {MAX_STORED_CELLS} trajectories × parameters, \
                             got {} × {d}",
                            self.samples
                        ),
                    ));
                }
            }
        }
        for r in &self.ranges {
            if !(r.min.is_finite() && r.max.is_finite() && r.min < r.max) {
                out.push((
                    "ranges",
                    format!(
                        "{}: expected min < max, got {} and {}",
                        r.name, r.min, r.max
                    ),
                ));
            } else if r.scale == Scale::Log && r.min <= 0.0 {
                out.push((
                    "ranges",
                    format!("{}: a log scale needs min > 0, got {}", r.name, r.min),
                ));
            }
        }
        out
    }
}

/// Which matrix (or role) a design point belongs to; see the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DesignBlock {
    /// Saltelli's matrix A.
    A,
    /// Saltelli's matrix B.
    B,
    /// Saltelli's AB_i: A with column i (index into [`Design::ranges`]) from B.
    AB(usize),
    /// A Latin-hypercube point.
    Lhs,
    /// A point of a Morris trajectory.
    Morris {
        /// Position in the trajectory, 0..=d.
        step: usize,
        /// The factor (index into [`Design::ranges`]) moved to reach this
        /// point from the previous one; None at step 0.
        param: Option<usize>,
        /// That move in unit coordinates: +Δ or −Δ; 0 at step 0.
        delta: f64,
    },
}

impl DesignBlock {
    /// Short label for tables: "A", "B", "AB", "lhs" or "morris".
    pub fn label(&self) -> &'static str {
        match self {
            DesignBlock::A => "A",
            DesignBlock::B => "B",
            DesignBlock::AB(_) => "AB",
            DesignBlock::Lhs => "lhs",
            DesignBlock::Morris { .. } => "morris",
        }
    }

    /// The parameter index the block is about: i of AB_i, or the Morris
    /// factor moved.
    pub fn param(&self) -> Option<usize> {
        match *self {
            DesignBlock::AB(i) => Some(i),
            DesignBlock::Morris { param, .. } => param,
            _ => None,
        }
    }

    /// The Morris step, None for other methods.
    pub fn step(&self) -> Option<usize> {
        match *self {
            DesignBlock::Morris { step, .. } => Some(step),
            _ => None,
        }
    }
}

impl fmt::Display for DesignBlock {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignBlock::AB(i) => write!(f, "AB{i}"),
            DesignBlock::Morris { step, .. } => write!(f, "morris step {step}"),
            b => f.write_str(b.label()),
        }
    }
}

/// A run's place in the design; see the module docs for the exact meaning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignPoint {
    /// Index of the point in the design, 0..[`Design::runs`].
    pub index: u64,
    /// Base sample j (sobol), point index (lhs) or trajectory t (morris).
    pub sample: u64,
    /// The matrix or trajectory step.
    pub block: DesignBlock,
}

/// Computes design points lazily from a checked [`Design`].
#[derive(Clone, Debug)]
pub struct DesignSampler {
    method: DesignMethod,
    d: usize,
    samples: u64,
    seed: u64,
    levels: u32,
    /// Sobol': one scramble seed per sequence dimension (2d).
    scrambles: Vec<u32>,
    /// LHS: stratum of sample j in dimension k at `k·N + j`.
    strata: Vec<u32>,
    /// Morris: start level of factor k in trajectory t at `t·d + k`.
    start_levels: Vec<u16>,
    /// Morris: factor moved at step s+1 of trajectory t at `t·d + s`.
    order: Vec<u16>,
    /// Morris: step (1..=d) at which factor k moves in trajectory t.
    move_step: Vec<u16>,
}

// Domain-separation tags of the random streams.
const TAG_SOBOL: u64 = 1;
const TAG_LHS_PERM: u64 = 2;
const TAG_LHS_JITTER: u64 = 3;
const TAG_MORRIS: u64 = 4;

impl DesignSampler {
    /// Prepare the tables of a design; `Err` with the problems of
    /// [`Design::check`] when it is not usable.
    pub fn new(design: &Design) -> Result<Self, Vec<(&'static str, String)>> {
        let problems = design.check();
        if !problems.is_empty() {
            return Err(problems);
        }
        let d = design.ranges.len();
        let mut s = DesignSampler {
            method: design.method,
            d,
            samples: design.samples,
            seed: design.seed,
            levels: design.levels,
            scrambles: Vec::new(),
            strata: Vec::new(),
            start_levels: Vec::new(),
            order: Vec::new(),
            move_step: Vec::new(),
        };
        match design.method {
            DesignMethod::Sobol => {
                s.scrambles = (0..2 * d as u64)
                    .map(|dim| (hash3(design.seed, TAG_SOBOL, dim) >> 32) as u32)
                    .collect();
            }
            DesignMethod::Lhs => {
                let n = design.samples as usize;
                s.strata = Vec::with_capacity(n * d);
                for k in 0..d {
                    let mut rng = SplitMix64::new(hash3(design.seed, TAG_LHS_PERM, k as u64));
                    let start = s.strata.len();
                    s.strata.extend(0..n as u32);
                    shuffle(&mut s.strata[start..], &mut rng);
                }
            }
            DesignMethod::Morris => {
                let r = design.samples as usize;
                let p = u64::from(design.levels);
                s.start_levels = Vec::with_capacity(r * d);
                s.order = Vec::with_capacity(r * d);
                s.move_step = vec![0; r * d];
                for t in 0..r {
                    let mut rng = SplitMix64::new(hash3(design.seed, TAG_MORRIS, t as u64));
                    for _ in 0..d {
                        s.start_levels.push(rng.below(p) as u16);
                    }
                    let start = s.order.len();
                    s.order.extend(0..d as u16);
                    shuffle(&mut s.order[start..], &mut rng);
                    for step in 0..d {
                        let k = usize::from(s.order[start + step]);
                        s.move_step[t * d + k] = (step + 1) as u16;
                    }
                }
            }
        }
        Ok(s)
    }

    /// Number of design points.
    pub fn len(&self) -> u64 {
        let d = self.d as u64;
        match self.method {
            DesignMethod::Sobol => self.samples * (d + 2),
            DesignMethod::Lhs => self.samples,
            DesignMethod::Morris => self.samples * (d + 1),
        }
    }

    /// Always false: a checked design has at least one point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The metadata of point `index` (< [`DesignSampler::len`]).
    pub fn point(&self, index: u64) -> DesignPoint {
        let d = self.d as u64;
        match self.method {
            DesignMethod::Sobol => {
                let (j, r) = (index / (d + 2), index % (d + 2));
                let block = match r {
                    0 => DesignBlock::A,
                    r if r == d + 1 => DesignBlock::B,
                    r => DesignBlock::AB((r - 1) as usize),
                };
                DesignPoint {
                    index,
                    sample: j,
                    block,
                }
            }
            DesignMethod::Lhs => DesignPoint {
                index,
                sample: index,
                block: DesignBlock::Lhs,
            },
            DesignMethod::Morris => {
                let (t, step) = (index / (d + 1), (index % (d + 1)) as usize);
                let block = if step == 0 {
                    DesignBlock::Morris {
                        step,
                        param: None,
                        delta: 0.0,
                    }
                } else {
                    let k = usize::from(self.order[t as usize * self.d + step - 1]);
                    let delta = self.morris_delta();
                    let up = self.morris_up(t as usize, k);
                    DesignBlock::Morris {
                        step,
                        param: Some(k),
                        delta: if up { delta } else { -delta },
                    }
                };
                DesignPoint {
                    index,
                    sample: t,
                    block,
                }
            }
        }
    }

    /// Unit coordinate of parameter `k` at point `index`, in [0, 1].
    pub fn unit(&self, index: u64, k: usize) -> f64 {
        let d = self.d as u64;
        match self.method {
            DesignMethod::Sobol => {
                let (j, r) = (index / (d + 2), index % (d + 2));
                let from_b = r == d + 1 || (r >= 1 && r - 1 == k as u64);
                let dim = if from_b { self.d + k } else { k };
                let x = nested_uniform_scramble(sobol_u32(j as u32, dim), self.scrambles[dim]);
                // Midpoint of the 2^-32 cell: exact in f64, never 0 or 1.
                (f64::from(x) + 0.5) * TWO_M32
            }
            DesignMethod::Lhs => {
                let (s, jitter) = self.lhs_cell(index, k);
                ((f64::from(s) + jitter) / self.samples as f64).min(1.0)
            }
            DesignMethod::Morris => {
                let level = self.morris_level(index, k);
                f64::from(level) / f64::from(self.levels - 1)
            }
        }
    }

    /// LHS: the stratum (0..N) of sample `j` in dimension `k` and its
    /// position within the stratum in [0, 1).
    pub fn lhs_cell(&self, j: u64, k: usize) -> (u32, f64) {
        let s = self.strata[k * self.samples as usize + j as usize];
        let h = hash3(self.seed ^ TAG_LHS_JITTER.rotate_left(32), k as u64, j);
        (s, (h >> 11) as f64 * TWO_M53)
    }

    /// Morris: the grid level (0..p) of factor `k` at point `index`.
    pub fn morris_level(&self, index: u64, k: usize) -> u32 {
        let d = self.d as u64;
        let (t, step) = ((index / (d + 1)) as usize, (index % (d + 1)) as usize);
        let start = u32::from(self.start_levels[t * self.d + k]);
        let half = self.levels / 2;
        if step < usize::from(self.move_step[t * self.d + k]) {
            start
        } else if self.morris_up(t, k) {
            start + half
        } else {
            start - half
        }
    }

    fn morris_up(&self, t: usize, k: usize) -> bool {
        u32::from(self.start_levels[t * self.d + k]) < self.levels / 2
    }

    /// Morris Δ = p/(2(p−1)) in unit coordinates.
    pub fn morris_delta(&self) -> f64 {
        f64::from(self.levels) / (2.0 * f64::from(self.levels - 1))
    }
}

const TWO_M32: f64 = 1.0 / 4_294_967_296.0;
const TWO_M53: f64 = 1.0 / 9_007_199_254_740_992.0;

// ---------------------------------------------------------------------------
// Random numbers: SplitMix64 (Steele, Lea, Flood 2014), fixed-width integer
// arithmetic only, so every platform draws the same numbers.

/// SplitMix64's output function: a bijective 64-bit mixer.
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn hash3(a: u64, b: u64, c: u64) -> u64 {
    const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;
    mix64(a.wrapping_add(GOLDEN) ^ mix64(b.wrapping_add(GOLDEN.wrapping_mul(2)) ^ mix64(c)))
}

/// A small seeded generator: SplitMix64.
#[derive(Clone, Debug)]
pub(crate) struct SplitMix64(u64);

impl SplitMix64 {
    pub(crate) fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.0)
    }

    /// Uniform in `0..n` (n > 0), without modulo bias (Lemire 2019).
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        let mut m = u128::from(self.next_u64()) * u128::from(n);
        if (m as u64) < n {
            let threshold = n.wrapping_neg() % n;
            while (m as u64) < threshold {
                m = u128::from(self.next_u64()) * u128::from(n);
            }
        }
        (m >> 64) as u64
    }
}

/// Fisher–Yates.
fn shuffle<T>(xs: &mut [T], rng: &mut SplitMix64) {
    for i in (1..xs.len()).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        xs.swap(i, j);
    }
}

// ---------------------------------------------------------------------------
// Sobol' sequence.

/// Dimensions of the direction-number table.
pub const SOBOL_DIMS: usize = 64;

/// Joe & Kuo, `new-joe-kuo-6.21201`, dimensions 2 to 64: degree s of the
/// primitive polynomial, its coefficients a, and the initial direction
/// numbers m_1..m_s. Dimension 1 is van der Corput's.
const JOE_KUO: [(u32, u32, [u32; 9]); SOBOL_DIMS - 1] = [
    (1, 0, [1, 0, 0, 0, 0, 0, 0, 0, 0]),
    (2, 1, [1, 3, 0, 0, 0, 0, 0, 0, 0]),
    (3, 1, [1, 3, 1, 0, 0, 0, 0, 0, 0]),
    (3, 2, [1, 1, 1, 0, 0, 0, 0, 0, 0]),
    (4, 1, [1, 1, 3, 3, 0, 0, 0, 0, 0]),
    (4, 4, [1, 3, 5, 13, 0, 0, 0, 0, 0]),
    (5, 2, [1, 1, 5, 5, 17, 0, 0, 0, 0]),
    (5, 4, [1, 1, 5, 5, 5, 0, 0, 0, 0]),
    (5, 7, [1, 1, 7, 11, 19, 0, 0, 0, 0]),
    (5, 11, [1, 1, 5, 1, 1, 0, 0, 0, 0]),
    (5, 13, [1, 1, 1, 3, 11, 0, 0, 0, 0]),
    (5, 14, [1, 3, 5, 5, 31, 0, 0, 0, 0]),
    (6, 1, [1, 3, 3, 9, 7, 49, 0, 0, 0]),
    (6, 13, [1, 1, 1, 15, 21, 21, 0, 0, 0]),
    (6, 16, [1, 3, 1, 13, 27, 49, 0, 0, 0]),
    (6, 19, [1, 1, 1, 15, 7, 5, 0, 0, 0]),
    (6, 22, [1, 3, 1, 15, 13, 25, 0, 0, 0]),
    (6, 25, [1, 1, 5, 5, 19, 61, 0, 0, 0]),
    (7, 1, [1, 3, 7, 11, 23, 15, 103, 0, 0]),
    (7, 4, [1, 3, 7, 13, 13, 15, 69, 0, 0]),
    (7, 7, [1, 1, 3, 13, 7, 35, 63, 0, 0]),
    (7, 8, [1, 3, 5, 9, 1, 25, 53, 0, 0]),
    (7, 14, [1, 3, 1, 13, 9, 35, 107, 0, 0]),
    (7, 19, [1, 3, 1, 5, 27, 61, 31, 0, 0]),
    (7, 21, [1, 1, 5, 11, 19, 41, 61, 0, 0]),
    (7, 28, [1, 3, 5, 3, 3, 13, 69, 0, 0]),
    (7, 31, [1, 1, 7, 13, 1, 19, 1, 0, 0]),
    (7, 32, [1, 3, 7, 5, 13, 19, 59, 0, 0]),
    (7, 37, [1, 1, 3, 9, 25, 29, 41, 0, 0]),
    (7, 41, [1, 3, 5, 13, 23, 1, 55, 0, 0]),
    (7, 42, [1, 3, 7, 3, 13, 59, 17, 0, 0]),
    (7, 50, [1, 3, 1, 3, 5, 53, 69, 0, 0]),
    (7, 55, [1, 1, 5, 5, 23, 33, 13, 0, 0]),
    (7, 56, [1, 1, 7, 7, 1, 61, 123, 0, 0]),
    (7, 59, [1, 1, 7, 9, 13, 61, 49, 0, 0]),
    (7, 62, [1, 3, 3, 5, 3, 55, 33, 0, 0]),
    (8, 14, [1, 3, 1, 15, 31, 13, 49, 245, 0]),
    (8, 21, [1, 3, 5, 15, 31, 59, 63, 97, 0]),
    (8, 22, [1, 3, 1, 11, 11, 11, 77, 249, 0]),
    (8, 38, [1, 3, 1, 11, 27, 43, 71, 9, 0]),
    (8, 47, [1, 1, 7, 15, 21, 11, 81, 45, 0]),
    (8, 49, [1, 3, 7, 3, 25, 31, 65, 79, 0]),
    (8, 50, [1, 3, 1, 1, 19, 11, 3, 205, 0]),
    (8, 52, [1, 1, 5, 9, 19, 21, 29, 157, 0]),
    (8, 56, [1, 3, 7, 11, 1, 33, 89, 185, 0]),
    (8, 67, [1, 3, 3, 3, 15, 9, 79, 71, 0]),
    (8, 70, [1, 3, 7, 11, 15, 39, 119, 27, 0]),
    (8, 84, [1, 1, 3, 1, 11, 31, 97, 225, 0]),
    (8, 97, [1, 1, 1, 3, 23, 43, 57, 177, 0]),
    (8, 103, [1, 3, 7, 7, 17, 17, 37, 71, 0]),
    (8, 115, [1, 3, 1, 5, 27, 63, 123, 213, 0]),
    (8, 122, [1, 1, 3, 5, 11, 43, 53, 133, 0]),
    (9, 8, [1, 3, 5, 5, 29, 17, 47, 173, 479]),
    (9, 13, [1, 3, 3, 11, 3, 1, 109, 9, 69]),
    (9, 16, [1, 1, 1, 5, 17, 39, 23, 5, 343]),
    (9, 22, [1, 3, 1, 5, 25, 15, 31, 103, 499]),
    (9, 25, [1, 1, 1, 11, 11, 17, 63, 105, 183]),
    (9, 44, [1, 1, 5, 11, 9, 29, 97, 231, 363]),
    (9, 47, [1, 1, 5, 15, 19, 45, 41, 7, 383]),
    (9, 52, [1, 3, 7, 7, 31, 19, 83, 137, 221]),
    (9, 55, [1, 1, 1, 3, 23, 15, 111, 223, 83]),
    (9, 59, [1, 1, 5, 13, 31, 15, 55, 25, 161]),
    (9, 62, [1, 1, 3, 13, 25, 47, 39, 87, 257]),
];

/// Direction numbers V[dim][bit], 32-bit, computed at compile time.
static DIRECTIONS: [[u32; 32]; SOBOL_DIMS] = directions();

const fn directions() -> [[u32; 32]; SOBOL_DIMS] {
    let mut v = [[0u32; 32]; SOBOL_DIMS];
    let mut bit = 0;
    while bit < 32 {
        v[0][bit] = 1u32 << (31 - bit);
        bit += 1;
    }
    let mut dim = 1;
    while dim < SOBOL_DIMS {
        let (s, a, m) = JOE_KUO[dim - 1];
        let s = s as usize;
        let mut i = 0;
        while i < 32 {
            if i < s {
                v[dim][i] = m[i] << (31 - i);
            } else {
                let mut x = v[dim][i - s] ^ (v[dim][i - s] >> s);
                let mut k = 1;
                while k < s {
                    if (a >> (s - 1 - k)) & 1 == 1 {
                        x ^= v[dim][i - k];
                    }
                    k += 1;
                }
                v[dim][i] = x;
            }
            i += 1;
        }
        dim += 1;
    }
    v
}

/// Point `j` of the (unscrambled) Sobol' sequence in dimension `dim`, as a
/// 32-bit fraction; natural (not Gray-code) order, which gives the same set
/// for the first 2^k points.
pub(crate) fn sobol_u32(j: u32, dim: usize) -> u32 {
    let mut x = 0;
    let mut j = j;
    let mut bit = 0;
    while j != 0 {
        if j & 1 == 1 {
            x ^= DIRECTIONS[dim][bit];
        }
        j >>= 1;
        bit += 1;
    }
    x
}

/// Owen scrambling by hashing (Burley 2020, "Practical Hash-based Owen
/// Scrambling"): on the reversed bits, each step only lets lower bits act
/// on higher ones, so every digit is permuted depending on the digits before
/// it only, which keeps the (t, m, s)-net properties.
pub(crate) fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    let mut v = x.reverse_bits();
    v = v.wrapping_add(seed);
    v ^= v.wrapping_mul(0x6c50_b47c);
    v ^= v.wrapping_mul(0xb82f_1e52);
    v ^= v.wrapping_mul(0xc7af_e638);
    v ^= v.wrapping_mul(0x8d22_f6e6);
    v.reverse_bits()
}

// ---------------------------------------------------------------------------
// Deterministic exp and ln: fdlibm's e_exp.c and e_log.c (Sun, 1993), ported
// operation for operation. Platform libms may differ in the last bit; these
// use only IEEE basic operations (Rust does not contract them into FMAs).

const LN2_HI: f64 = f64::from_bits(0x3fe62e42_fee00000); // 6.93147180369123816490e-01
const LN2_LO: f64 = f64::from_bits(0x3dea39ef_35793c76); // 1.90821492927058770002e-10
const TWO54: f64 = f64::from_bits(0x43500000_00000000); // 1.80143985094819840000e+16
const LG1: f64 = f64::from_bits(0x3fe55555_55555593); // 6.666666666666735130e-01
const LG2: f64 = f64::from_bits(0x3fd99999_9997fa04); // 3.999999999940941908e-01
const LG3: f64 = f64::from_bits(0x3fd24924_94229359); // 2.857142874366239149e-01
const LG4: f64 = f64::from_bits(0x3fcc71c5_1d8e78af); // 2.222219843214978396e-01
const LG5: f64 = f64::from_bits(0x3fc74664_96cb03de); // 1.818357216161805012e-01
const LG6: f64 = f64::from_bits(0x3fc39a09_d078c69f); // 1.531383769920937332e-01
const LG7: f64 = f64::from_bits(0x3fc2f112_df3e5244); // 1.479819860511658591e-01

const O_THRESHOLD: f64 = f64::from_bits(0x40862e42_fefa39ef); // 7.09782712893383973096e+02
const U_THRESHOLD: f64 = f64::from_bits(0xc0874910_d52d3051); // -7.45133219101941108420e+02
const INVLN2: f64 = f64::from_bits(0x3ff71547_652b82fe); // 1.44269504088896338700e+00
const P1: f64 = f64::from_bits(0x3fc55555_5555553e); // 1.66666666666666019037e-01
const P2: f64 = f64::from_bits(0xbf66c16c_16bebd93); // -2.77777777770155933842e-03
const P3: f64 = f64::from_bits(0x3f11566a_af25de2c); // 6.61375632143793436117e-05
const P4: f64 = f64::from_bits(0xbebbbd41_c5d26bf1); // -1.65339022054652515390e-06
const P5: f64 = f64::from_bits(0x3e663769_72bea4d0); // 4.13813679705723846039e-08
const TWOM1000: f64 = f64::from_bits(0x01700000_00000000); // 9.33263618503218878990e-302

const ONE_THIRD: f64 = f64::from_bits(0x3fd55555_55555555); // 0.33333333333333333

fn high_word(x: f64) -> u32 {
    (x.to_bits() >> 32) as u32
}

fn with_high_word(x: f64, hi: u32) -> f64 {
    f64::from_bits((u64::from(hi) << 32) | (x.to_bits() & 0xffff_ffff))
}

/// Natural logarithm, bit-identical on every platform (fdlibm).
pub fn ln(x: f64) -> f64 {
    let mut x = x;
    let mut hx = high_word(x) as i32;
    let lx = x.to_bits() as u32;
    let mut k: i32 = 0;
    if hx < 0x0010_0000 {
        if ((hx & 0x7fff_ffff) as u32 | lx) == 0 {
            return f64::NEG_INFINITY;
        }
        if hx < 0 {
            return f64::NAN;
        }
        k -= 54;
        x *= TWO54;
        hx = high_word(x) as i32;
    }
    if hx >= 0x7ff0_0000 {
        return x + x;
    }
    k += (hx >> 20) - 1023;
    hx &= 0x000f_ffff;
    let i = (hx + 0x95f64) & 0x0010_0000;
    x = with_high_word(x, (hx | (i ^ 0x3ff0_0000)) as u32);
    k += i >> 20;
    let f = x - 1.0;
    if (0x000f_ffff & (2 + hx)) < 3 {
        if f == 0.0 {
            if k == 0 {
                return 0.0;
            }
            let dk = f64::from(k);
            return dk * LN2_HI + dk * LN2_LO;
        }
        let r = f * f * (0.5 - ONE_THIRD * f);
        if k == 0 {
            return f - r;
        }
        let dk = f64::from(k);
        return dk * LN2_HI - ((r - dk * LN2_LO) - f);
    }
    let s = f / (2.0 + f);
    let dk = f64::from(k);
    let z = s * s;
    let mut i = hx - 0x6147a;
    let w = z * z;
    let j = 0x6b851 - hx;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    i |= j;
    let r = t2 + t1;
    if i > 0 {
        let hfsq = 0.5 * f * f;
        if k == 0 {
            f - (hfsq - s * (hfsq + r))
        } else {
            dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f)
        }
    } else if k == 0 {
        f - s * (f - r)
    } else {
        dk * LN2_HI - ((s * (f - r) - dk * LN2_LO) - f)
    }
}

/// Exponential, bit-identical on every platform (fdlibm).
pub fn exp(x: f64) -> f64 {
    const LN2HI: [f64; 2] = [LN2_HI, -LN2_HI];
    const LN2LO: [f64; 2] = [LN2_LO, -LN2_LO];
    const HALF: [f64; 2] = [0.5, -0.5];
    let mut x = x;
    let mut hx = high_word(x);
    let xsb = (hx >> 31) as usize;
    hx &= 0x7fff_ffff;
    if hx >= 0x4086_2E42 {
        if hx >= 0x7ff0_0000 {
            if ((hx & 0xfffff) | x.to_bits() as u32) != 0 {
                return x + x;
            }
            return if xsb == 0 { x } else { 0.0 };
        }
        if x > O_THRESHOLD {
            return f64::INFINITY;
        }
        if x < U_THRESHOLD {
            return 0.0;
        }
    }
    let (hi, lo, k): (f64, f64, i32);
    if hx > 0x3fd6_2e42 {
        if hx < 0x3FF0_A2B2 {
            hi = x - LN2HI[xsb];
            lo = LN2LO[xsb];
            k = 1 - 2 * xsb as i32;
        } else {
            k = (INVLN2 * x + HALF[xsb]) as i32;
            let t = f64::from(k);
            hi = x - t * LN2HI[0];
            lo = t * LN2LO[0];
        }
        x = hi - lo;
    } else if hx < 0x3e30_0000 {
        return 1.0 + x;
    } else {
        hi = 0.0;
        lo = 0.0;
        k = 0;
    }
    let t = x * x;
    let c = x - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
    if k == 0 {
        return 1.0 - ((x * c) / (c - 2.0) - x);
    }
    let y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi);
    if k >= -1021 {
        f64::from_bits(y.to_bits().wrapping_add((i64::from(k) << 52) as u64))
    } else {
        let y = f64::from_bits(y.to_bits().wrapping_add((i64::from(k + 1000) << 52) as u64));
        y * TWOM1000
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn design(method: DesignMethod, samples: u64, seed: u64, d: usize) -> Design {
        Design {
            method,
            samples,
            seed,
            levels: 4,
            ranges: (0..d)
                .map(|k| DesignRange {
                    name: format!("p{k}"),
                    min: 1.0,
                    max: 10.0,
                    scale: if k % 2 == 0 {
                        Scale::Linear
                    } else {
                        Scale::Log
                    },
                })
                .collect(),
        }
    }

    fn units(s: &DesignSampler, d: usize) -> Vec<Vec<f64>> {
        (0..s.len())
            .map(|i| (0..d).map(|k| s.unit(i, k)).collect())
            .collect()
    }

    #[test]
    fn fdlibm_constants_have_their_documented_bits() {
        // fdlibm gives each constant in decimal and in hex; they must agree.
        let cases: [(f64, &str); 20] = [
            (LN2_HI, "6.93147180369123816490e-01"),
            (LN2_LO, "1.90821492927058770002e-10"),
            (TWO54, "1.80143985094819840000e+16"),
            (LG1, "6.666666666666735130e-01"),
            (LG2, "3.999999999940941908e-01"),
            (LG3, "2.857142874366239149e-01"),
            (LG4, "2.222219843214978396e-01"),
            (LG5, "1.818357216161805012e-01"),
            (LG6, "1.531383769920937332e-01"),
            (LG7, "1.479819860511658591e-01"),
            (O_THRESHOLD, "7.09782712893383973096e+02"),
            (U_THRESHOLD, "-7.45133219101941108420e+02"),
            (INVLN2, "1.44269504088896338700e+00"),
            (P1, "1.66666666666666019037e-01"),
            (P2, "-2.77777777770155933842e-03"),
            (P3, "6.61375632143793436117e-05"),
            (P4, "-1.65339022054652515390e-06"),
            (P5, "4.13813679705723846039e-08"),
            (TWOM1000, "9.33263618503218878990e-302"),
            (ONE_THIRD, "0.33333333333333333"),
        ];
        for (x, decimal) in cases {
            assert_eq!(
                x.to_bits(),
                decimal.parse::<f64>().unwrap().to_bits(),
                "{decimal}"
            );
        }
    }

    fn ulps(a: f64, b: f64) -> u64 {
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn exp_and_ln_agree_with_libm_within_an_ulp() {
        let mut rng = SplitMix64::new(7);
        for _ in 0..200_000 {
            // Positive doubles over many binades, and moderate arguments.
            let x = f64::from_bits(rng.next_u64() % 0x7fe0_0000_0000_0000 + 1);
            assert!(
                ulps(ln(x), x.ln()) <= 1,
                "ln {x:e}: {} vs {}",
                ln(x),
                x.ln()
            );
            let y = (rng.next_u64() >> 11) as f64 * TWO_M53 * 1400.0 - 700.0;
            assert!(
                ulps(exp(y), y.exp()) <= 1,
                "exp {y:e}: {} vs {}",
                exp(y),
                y.exp()
            );
        }
        for x in [1.0, 2.0, 0.5, 10.0, 1e-310, f64::MAX, f64::MIN_POSITIVE] {
            assert!(ulps(ln(x), x.ln()) <= 1, "ln {x:e}");
        }
        assert_eq!(ln(1.0), 0.0);
        assert_eq!(exp(0.0), 1.0);
        assert!(ln(-1.0).is_nan() && ln(f64::NAN).is_nan());
        assert_eq!(ln(0.0), f64::NEG_INFINITY);
        assert_eq!(exp(1000.0), f64::INFINITY);
        assert_eq!(exp(-1000.0), 0.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert!(ulps(exp(-740.0), (-740.0f64).exp()) <= 1);
    }

    #[test]
    fn joe_kuo_table_is_well_formed() {
        for (dim, &(s, a, m)) in JOE_KUO.iter().enumerate() {
            // m_i odd and below 2^i; nothing past the degree.
            for (i, &mi) in m.iter().enumerate() {
                if i < s as usize {
                    assert!(
                        mi % 2 == 1 && mi < (1 << (i + 1)),
                        "dim {} m{}",
                        dim + 2,
                        i + 1
                    );
                } else {
                    assert_eq!(mi, 0, "dim {}", dim + 2);
                }
            }
            // The polynomial x^s + a_1 x^(s-1) + ... + a_(s-1) x + 1 must be
            // primitive: x has order 2^s - 1 modulo it.
            let poly = (1u32 << s) | (a << 1) | 1;
            let order = (1u32 << s) - 1;
            let mut r = 1u32;
            for e in 1..=order {
                r <<= 1;
                if r & (1 << s) != 0 {
                    r ^= poly;
                }
                assert!(r != 1 || e == order, "dim {} not primitive", dim + 2);
            }
            assert_eq!(r, 1, "dim {}", dim + 2);
        }
        // Polynomials are listed by degree, increasing a within a degree.
        for w in JOE_KUO.windows(2) {
            assert!((w[0].0, w[0].1) < (w[1].0, w[1].1));
        }
    }

    #[test]
    fn sobol_first_points_match_the_reference() {
        // Joe & Kuo's first eight 3-d points (Gray-code order); natural order
        // gives the same set.
        let expected = [
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.75, 0.25, 0.25],
            [0.25, 0.75, 0.75],
            [0.375, 0.375, 0.625],
            [0.875, 0.875, 0.125],
            [0.625, 0.125, 0.875],
            [0.125, 0.625, 0.375],
        ];
        let mut got: Vec<[u64; 3]> = (0..8)
            .map(|j| [0, 1, 2].map(|d| u64::from(sobol_u32(j, d))))
            .collect();
        let mut want: Vec<[u64; 3]> = expected
            .iter()
            .map(|p| p.map(|x| (x * 4_294_967_296.0) as u64))
            .collect();
        got.sort();
        want.sort();
        assert_eq!(got, want);
    }

    #[test]
    fn scrambled_sobol_is_stratified_in_every_dimension() {
        // Any 2^k points of a (scrambled) Sobol' sequence put one point in
        // each interval [i/2^k, (i+1)/2^k) of every dimension.
        let n = 256u32;
        for dim in 0..SOBOL_DIMS {
            for seed in [0u32, 0xdead_beef] {
                let mut seen = vec![false; n as usize];
                for j in 0..n {
                    let x = nested_uniform_scramble(sobol_u32(j, dim), seed);
                    let cell = (x >> 24) as usize;
                    assert!(!seen[cell], "dim {dim} cell {cell}");
                    seen[cell] = true;
                }
            }
        }
        // Pairs of dimensions of the first 2^10 points: every 2^5 × 2^5 cell
        // holds one point when the pair has t = 0; check it for dims 0 and 1.
        let mut grid = vec![0u32; 1024];
        for j in 0..1024 {
            let x = sobol_u32(j, 0) >> 27;
            let y = sobol_u32(j, 1) >> 27;
            grid[(x * 32 + y) as usize] += 1;
        }
        assert!(grid.iter().all(|&c| c == 1));
    }

    #[test]
    fn designs_are_deterministic_and_depend_on_the_seed() {
        for method in [DesignMethod::Sobol, DesignMethod::Lhs, DesignMethod::Morris] {
            let a = DesignSampler::new(&design(method, 16, 42, 3)).unwrap();
            let b = DesignSampler::new(&design(method, 16, 42, 3)).unwrap();
            let c = DesignSampler::new(&design(method, 16, 43, 3)).unwrap();
            assert_eq!(units(&a, 3), units(&b, 3), "{method:?}");
            assert_ne!(units(&a, 3), units(&c, 3), "{method:?}");
        }
    }

    #[test]
    fn saltelli_matrices_share_columns() {
        let d = 4;
        let des = design(DesignMethod::Sobol, 32, 1, d);
        assert_eq!(des.runs(), Some(32 * 6));
        let s = DesignSampler::new(&des).unwrap();
        for j in 0..32u64 {
            let base = j * (d as u64 + 2);
            let a: Vec<f64> = (0..d).map(|k| s.unit(base, k)).collect();
            let b: Vec<f64> = (0..d).map(|k| s.unit(base + d as u64 + 1, k)).collect();
            assert_eq!(s.point(base).block, DesignBlock::A);
            assert_eq!(s.point(base + d as u64 + 1).block, DesignBlock::B);
            for i in 0..d {
                let idx = base + 1 + i as u64;
                let p = s.point(idx);
                assert_eq!(p.block, DesignBlock::AB(i));
                assert_eq!(p.sample, j);
                for k in 0..d {
                    let want = if k == i { b[k] } else { a[k] };
                    assert_eq!(s.unit(idx, k), want);
                }
            }
            // A and B are different sequence dimensions.
            assert!(a.iter().zip(&b).all(|(x, y)| x != y));
            assert!(a.iter().chain(&b).all(|&u| u > 0.0 && u < 1.0));
        }
        // The A columns are stratified (scrambled Sobol' with N = 2^5).
        for k in 0..d {
            let mut cells: Vec<u64> = (0..32).map(|j| (s.unit(j * 6, k) * 32.0) as u64).collect();
            cells.sort();
            assert_eq!(cells, (0..32).collect::<Vec<_>>());
        }
    }

    #[test]
    fn lhs_hits_every_stratum_once() {
        let (n, d) = (97u64, 5);
        let s = DesignSampler::new(&design(DesignMethod::Lhs, n, 9, d)).unwrap();
        for k in 0..d {
            let mut hit = vec![false; n as usize];
            for j in 0..n {
                let (cell, jitter) = s.lhs_cell(j, k);
                assert!((0.0..1.0).contains(&jitter));
                assert!(!hit[cell as usize]);
                hit[cell as usize] = true;
                let u = s.unit(j, k);
                let lo = f64::from(cell) / n as f64;
                let hi = f64::from(cell + 1) / n as f64;
                assert!(u >= lo - 1e-15 && u <= hi + 1e-15);
            }
            assert!(hit.iter().all(|&h| h));
        }
    }

    #[test]
    fn morris_trajectories_move_one_factor_per_step() {
        let (r, d) = (20u64, 4usize);
        let des = design(DesignMethod::Morris, r, 5, d);
        assert_eq!(des.runs(), Some(r * 5));
        let s = DesignSampler::new(&des).unwrap();
        let delta = s.morris_delta();
        assert_eq!(delta, 4.0 / 6.0);
        for t in 0..r {
            let mut moved = vec![false; d];
            for step in 1..=d as u64 {
                let idx = t * (d as u64 + 1) + step;
                let p = s.point(idx);
                assert_eq!(p.sample, t);
                let DesignBlock::Morris {
                    step: st,
                    param: Some(k),
                    delta: dl,
                } = p.block
                else {
                    panic!("{:?}", p.block)
                };
                assert_eq!(st as u64, step);
                assert!(!moved[k]);
                moved[k] = true;
                for j in 0..d {
                    let (x0, x1) = (s.unit(idx - 1, j), s.unit(idx, j));
                    if j == k {
                        assert!((x1 - x0 - dl).abs() < 1e-15, "{x0} {x1} {dl}");
                        assert!(dl.abs() == delta);
                    } else {
                        assert_eq!(x0, x1);
                    }
                    assert!((0.0..=1.0).contains(&x1));
                }
            }
            assert!(moved.iter().all(|&m| m));
        }
        assert_eq!(s.point(0).block.step(), Some(0));
        assert_eq!(s.point(0).block.param(), None);
    }

    #[test]
    fn ranges_map_endpoints_exactly_and_stay_inside() {
        let lin = DesignRange {
            name: "x".into(),
            min: 0.05,
            max: 10.0,
            scale: Scale::Linear,
        };
        let log = DesignRange {
            scale: Scale::Log,
            ..lin.clone()
        };
        for r in [&lin, &log] {
            assert_eq!(r.value(0.0), 0.05);
            assert_eq!(r.value(1.0), 10.0);
            for i in 0..=1000 {
                let v = r.value(f64::from(i) / 1000.0);
                assert!((0.05..=10.0).contains(&v));
            }
        }
        assert!((log.value(0.5) - (0.05f64 * 10.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn check_explains_bad_designs() {
        let mut d = design(DesignMethod::Sobol, 500, 0, 2);
        let msg = d.check()[0].1.clone();
        assert!(
            msg.contains("power of two") && msg.contains("256 or 512"),
            "{msg}"
        );
        d.method = DesignMethod::Morris;
        d.levels = 5;
        assert!(d.check()[0].1.contains("even"));
        d.ranges.clear();
        assert!(!d.check().is_empty());
    }
}
