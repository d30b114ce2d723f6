//! The music encoder's residual layer as one direct convolution: reflect padding by one, a 3×3
//! convolution with its folded batch norm, ReLU, and the skip connection (none, the input, or a
//! 1×1 projection of it), in one pass over channels-first `(C, T, F)` data.
//!
//! tract runs these 3×3 convolutions as a matrix product over a lazily gathered im2col of the
//! input: with 16–32 output channels, each gathered value is used only 16–32 times, and the
//! gather costs as much as the products. Here the outputs of 4–8 channels × 16–64 frequency
//! bins stay in vector registers while the kernel walks the inputs' channels and taps; each
//! input vector is loaded once per tap and used for every output channel of the block.
//!
//! Two instruction sets ([`Simd`]), chosen at run time: AVX-512F (16 lanes, 32 registers) and
//! AVX2 with FMA (8 lanes, 16 registers: fewer outputs per block). One kernel body is written
//! once and compiled for each. Elsewhere (or with `CONDUCTOR_SIMD=none`) tract keeps its own
//! convolution.

#![allow(unsafe_code)] // SIMD intrinsics behind a runtime CPU check; see `run`.

use std::sync::OnceLock;

/// Kernel taps of a 3×3 convolution.
const TAPS: usize = 9;

/// The vector instruction set a kernel runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simd {
    /// AVX-512F: 16 f32 lanes.
    Avx512,
    /// AVX2 and FMA: 8 f32 lanes (most laptops; AMD before Zen 4).
    Avx2,
}

/// The environment variable that asks for a lesser instruction set than the CPU has:
/// `avx2` (the AVX2 path on an AVX-512 CPU, to measure it) or `none` (tract's convolution).
pub const SIMD_VARIABLE: &str = "CONDUCTOR_SIMD";

impl Simd {
    /// Every instruction set, best first.
    pub const ALL: [Simd; 2] = [Simd::Avx512, Simd::Avx2];

    /// f32 lanes of one register.
    pub const fn lanes(self) -> usize {
        match self {
            Simd::Avx512 => 16,
            Simd::Avx2 => 8,
        }
    }

    /// Its name, as [`SIMD_VARIABLE`] takes it.
    pub const fn name(self) -> &'static str {
        match self {
            Simd::Avx512 => "avx512",
            Simd::Avx2 => "avx2",
        }
    }

    /// Whether this CPU has it.
    pub fn supported(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            match self {
                Simd::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
                Simd::Avx2 => {
                    std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma")
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }

    /// The best instruction set this CPU has, or the lesser one [`SIMD_VARIABLE`] asks for
    /// (read once; an unknown value is ignored); `None`: tract's convolution.
    pub fn chosen() -> Option<Simd> {
        static CHOSEN: OnceLock<Option<Simd>> = OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let asked = std::env::var(SIMD_VARIABLE).ok();
            let best = Self::ALL.into_iter().find(|s| s.supported());
            match asked.as_deref().map(str::trim) {
                Some("none") => None,
                Some(name) => match Self::ALL.into_iter().find(|s| s.name() == name) {
                    Some(asked) if asked.supported() => Some(asked),
                    _ => best,
                },
                None => best,
            }
        })
    }
}

/// The skip connection added after the ReLU.
#[derive(Debug, Clone, PartialEq)]
pub enum Skip {
    /// None: the layer's output is the ReLU's.
    None,
    /// The layer's input (as many channels in as out).
    Identity,
    /// A 1×1 convolution of the input: `weights` `(C_out, C_in)` row-major, `bias` `(C_out)`.
    Projection {
        /// `(C_out, C_in)` row-major.
        weights: Vec<f32>,
        /// `(C_out)`.
        bias: Vec<f32>,
    },
}

/// How many output channels × frequency vectors one block of the kernel keeps in registers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Blocking {
    /// 4 channels × 4 vectors (16 accumulators): AVX-512's fastest where 64 bins divide the width.
    Channels4x4,
    /// 8 channels × 2 vectors.
    Channels8x2,
    /// 4 channels × 2 vectors: AVX2's (8 of its 16 registers accumulate).
    Channels4x2,
    /// 4 channels × 1 vector: any width that is a multiple of the lanes.
    Channels4x1,
}

impl Blocking {
    const fn channels(self) -> usize {
        match self {
            Blocking::Channels8x2 => 8,
            Blocking::Channels4x4 | Blocking::Channels4x2 | Blocking::Channels4x1 => 4,
        }
    }

    /// The blocking for `simd` on `width` bins and `channels_out` outputs, if any.
    fn choose(simd: Simd, width: usize, channels_out: usize) -> Option<Self> {
        let lanes = simd.lanes();
        let by4 = channels_out.is_multiple_of(4);
        match simd {
            Simd::Avx512 if width.is_multiple_of(4 * lanes) && by4 => Some(Blocking::Channels4x4),
            Simd::Avx512 if width.is_multiple_of(2 * lanes) && channels_out.is_multiple_of(8) => {
                Some(Blocking::Channels8x2)
            }
            Simd::Avx2 if width.is_multiple_of(2 * lanes) && by4 => Some(Blocking::Channels4x2),
            _ if by4 => Some(Blocking::Channels4x1),
            _ => None,
        }
    }
}

/// Why a layer cannot run on this kernel (tract's convolution then stays).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unsupported {
    /// The CPU has neither AVX-512F nor AVX2 with FMA (or `CONDUCTOR_SIMD=none`).
    #[error("the CPU has neither AVX-512F nor AVX2 with FMA (or {SIMD_VARIABLE}=none)")]
    NoSimd,
    /// The widths or channel counts do not fit the blocking.
    #[error("{0}")]
    Shape(String),
}

/// A residual 3×3 layer packed for the kernel.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualConv3x3 {
    channels_in: usize,
    channels_out: usize,
    /// Frequency bins `F` of the layer's input and output.
    width: usize,
    simd: Simd,
    blocking: Blocking,
    /// `(C_out / B, C_in, 9, B)`: the B output channels of a block side by side per tap.
    kernel: Vec<f32>,
    /// `(C_out)`.
    bias: Vec<f32>,
    skip: PackedSkip,
}

#[derive(Debug, Clone, PartialEq)]
enum PackedSkip {
    None,
    Identity,
    /// `(C_out / B, C_in, B)` and `(C_out)`.
    Projection {
        weights: Vec<f32>,
        bias: Vec<f32>,
    },
}

impl ResidualConv3x3 {
    /// Whether this CPU has the kernel ([`Simd::chosen`]).
    pub fn available() -> bool {
        Simd::chosen().is_some()
    }

    /// Packs a layer for the chosen instruction set: `kernel` `(C_out, C_in, 3, 3)` and `bias`
    /// `(C_out)` row-major, for inputs `width` frequency bins wide.
    pub fn new(
        channels_in: usize,
        channels_out: usize,
        width: usize,
        kernel: &[f32],
        bias: &[f32],
        skip: Skip,
    ) -> Result<Self, Unsupported> {
        let simd = Simd::chosen().ok_or(Unsupported::NoSimd)?;
        Self::with_simd(simd, channels_in, channels_out, width, kernel, bias, skip)
    }

    /// [`new`](Self::new) for `simd`, which this CPU must have.
    pub fn with_simd(
        simd: Simd,
        channels_in: usize,
        channels_out: usize,
        width: usize,
        kernel: &[f32],
        bias: &[f32],
        skip: Skip,
    ) -> Result<Self, Unsupported> {
        if !simd.supported() {
            return Err(Unsupported::NoSimd);
        }
        let lanes = simd.lanes();
        let shape = |s: String| Err(Unsupported::Shape(s));
        if channels_in == 0 || channels_out == 0 {
            return shape(format!("{channels_in} → {channels_out} channels"));
        }
        if kernel.len() != channels_out * channels_in * TAPS || bias.len() != channels_out {
            return shape(format!(
                "kernel of {} values and bias of {} for {channels_in} → {channels_out} channels",
                kernel.len(),
                bias.len()
            ));
        }
        if width == 0 || !width.is_multiple_of(lanes) {
            return shape(format!(
                "width {width} is not a positive multiple of {lanes}"
            ));
        }
        let Some(blocking) = Blocking::choose(simd, width, channels_out) else {
            return shape(format!(
                "{channels_out} output channels: not a multiple of 4"
            ));
        };
        let block = blocking.channels();
        let mut packed = vec![0.0; kernel.len()];
        for o in 0..channels_out {
            for i in 0..channels_in {
                for tap in 0..TAPS {
                    packed[((o / block * channels_in + i) * TAPS + tap) * block + o % block] =
                        kernel[(o * channels_in + i) * TAPS + tap];
                }
            }
        }
        let skip = match skip {
            Skip::None => PackedSkip::None,
            Skip::Identity if channels_in == channels_out => PackedSkip::Identity,
            Skip::Identity => {
                return shape(format!(
                    "an identity skip needs as many channels in as out ({channels_in} → {channels_out})"
                ));
            }
            Skip::Projection { weights, bias } => {
                if weights.len() != channels_out * channels_in || bias.len() != channels_out {
                    return shape(format!(
                        "projection of {} values and bias of {} for {channels_in} → {channels_out} channels",
                        weights.len(),
                        bias.len()
                    ));
                }
                let mut packed = vec![0.0; weights.len()];
                for o in 0..channels_out {
                    for i in 0..channels_in {
                        packed[(o / block * channels_in + i) * block + o % block] =
                            weights[o * channels_in + i];
                    }
                }
                PackedSkip::Projection {
                    weights: packed,
                    bias,
                }
            }
        };
        Ok(Self {
            channels_in,
            channels_out,
            width,
            simd,
            blocking,
            kernel: packed,
            bias: bias.to_vec(),
            skip,
        })
    }

    /// Input channels.
    pub fn channels_in(&self) -> usize {
        self.channels_in
    }

    /// Output channels.
    pub fn channels_out(&self) -> usize {
        self.channels_out
    }

    /// Frequency bins of the input and output.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The instruction set it runs on.
    pub fn simd(&self) -> Simd {
        self.simd
    }

    /// Multiply-adds per output frame (one time step, all channels and bins).
    pub fn macs_per_frame(&self) -> usize {
        let projection = match self.skip {
            PackedSkip::Projection { .. } => self.channels_in,
            _ => 0,
        };
        self.channels_out * (self.channels_in * TAPS + projection) * self.width
    }

    /// Runs the layer on one `(C_in, T, F)` input into a `(C_out, T, F)` output, `T ≥ 2` frames.
    pub fn run(&self, input: &[f32], frames: usize, output: &mut [f32]) -> Result<(), String> {
        let (f, t) = (self.width, frames);
        if t < 2 {
            return Err(format!("{t} frames: reflect padding needs at least 2"));
        }
        if input.len() != self.channels_in * t * f || output.len() != self.channels_out * t * f {
            return Err(format!(
                "buffers of {} and {} values for ({}, {t}, {f}) → ({}, {t}, {f})",
                input.len(),
                output.len(),
                self.channels_in,
                self.channels_out
            ));
        }
        #[cfg(target_arch = "x86_64")]
        {
            let mut rows = vec![0.0; self.channels_in * 3 * (f + 2)];
            // SAFETY: `new` only builds a layer for an instruction set this CPU has; the
            // lengths of `input`, `output` and the packed weights were checked against
            // (C, T, F) here and in `new`, and the kernel reads and writes only inside them
            // (see `layer` in `simd_kernel!`).
            unsafe {
                match (self.simd, self.blocking) {
                    (Simd::Avx512, Blocking::Channels4x4) => {
                        avx512::layer::<4, 4>(self, input, t, output, &mut rows)
                    }
                    (Simd::Avx512, Blocking::Channels8x2) => {
                        avx512::layer::<8, 2>(self, input, t, output, &mut rows)
                    }
                    (Simd::Avx512, _) => avx512::layer::<4, 1>(self, input, t, output, &mut rows),
                    (Simd::Avx2, Blocking::Channels4x2) => {
                        avx2::layer::<4, 2>(self, input, t, output, &mut rows)
                    }
                    (Simd::Avx2, _) => avx2::layer::<4, 1>(self, input, t, output, &mut rows),
                }
            }
            Ok(())
        }
        #[cfg(not(target_arch = "x86_64"))]
        Err("no vector kernel on this architecture".into())
    }
}

/// Index of frame `i` (may be −1 or `n`) after reflect padding by one.
fn reflect(i: isize, n: usize) -> usize {
    if i < 0 {
        1
    } else if i as usize >= n {
        n - 2
    } else {
        i as usize
    }
}

/// One kernel body for each instruction set: the module `$name` with `layer`, compiled with
/// `$feature`, `$lanes` f32 lanes a register and these intrinsics.
macro_rules! simd_kernel {
    ($name:ident, $feature:literal, $lanes:expr,
     setzero: $setzero:ident, set1: $set1:ident, loadu: $loadu:ident, storeu: $storeu:ident,
     fmadd: $fmadd:ident, max: $max:ident, add: $add:ident) => {
        #[cfg(target_arch = "x86_64")]
        mod $name {
            use std::arch::x86_64::*;

            use super::{PackedSkip, ResidualConv3x3, TAPS, reflect};

            /// f32 lanes of a register.
            const LANES: usize = $lanes;

            /// The whole layer, frame by frame. `rows` (`(C_in, 3, F + 2)`) is a ring of the input
            /// rows with their reflected edge bins: frame `r` sits in slot `r mod 3`, each frame is
            /// copied in once, and reflection at either end reads frames already there (frame −1 is
            /// frame 1, frame T is frame T − 2). Then every block of `B` output channels × `V` vectors
            /// of bins is accumulated over channels and taps.
            ///
            /// # Safety
            /// The instruction set must be available; `input` is `(C_in, t, F)`, `output` `(C_out, t, F)`, `t ≥ 2`,
            /// `F` a multiple of LANES and `C_out` of `B` (checked by the caller and `new`).
            #[target_feature(enable = $feature)]
            pub(super) unsafe fn layer<const B: usize, const V: usize>(
                layer: &ResidualConv3x3,
                input: &[f32],
                t: usize,
                output: &mut [f32],
                rows: &mut [f32],
            ) {
                let (ci_n, f) = (layer.channels_in, layer.width);
                let stride = f + 2;
                let load = |rows: &mut [f32], frame: usize| {
                    for ci in 0..ci_n {
                        let src = &input[(ci * t + frame) * f..][..f];
                        let dst = &mut rows[(ci * 3 + frame % 3) * stride..][..stride];
                        dst[1..=f].copy_from_slice(src);
                        dst[0] = src[1];
                        dst[f + 1] = src[f - 2];
                    }
                };
                load(rows, 0);
                for tt in 0..t {
                    if tt + 1 < t {
                        load(rows, tt + 1);
                    }
                    let slots = [
                        reflect(tt as isize - 1, t) % 3,
                        tt % 3,
                        reflect(tt as isize + 1, t) % 3,
                    ];
                    for block in 0..layer.channels_out / B {
                        let mut f0 = 0;
                        while f0 + V * LANES <= f {
                            // SAFETY: f0 + LANES·V ≤ F; the rest as this function's contract.
                            unsafe {
                                tile::<B, V>(layer, input, t, output, rows, slots, tt, block, f0)
                            };
                            f0 += V * LANES;
                        }
                        while f0 < f {
                            // SAFETY: F is a multiple of LANES, so f0 + LANES ≤ F.
                            unsafe {
                                tile::<B, 1>(layer, input, t, output, rows, slots, tt, block, f0)
                            };
                            f0 += LANES;
                        }
                    }
                }
            }

            /// One block: output channels `block·B .. block·B + B`, bins `f0 .. f0 + LANES·V`, frame `tt`.
            ///
            /// # Safety
            /// As [`layer`], with `f0 + LANES·V ≤ F` and the ring's `slots` holding frame `tt`'s rows.
            #[target_feature(enable = $feature)]
            #[allow(clippy::too_many_arguments)]
            #[inline]
            unsafe fn tile<const B: usize, const V: usize>(
                layer: &ResidualConv3x3,
                input: &[f32],
                t: usize,
                output: &mut [f32],
                rows: &[f32],
                slots: [usize; 3],
                tt: usize,
                block: usize,
                f0: usize,
            ) {
                let (ci_n, f) = (layer.channels_in, layer.width);
                let stride = f + 2;
                let weights = &layer.kernel[block * ci_n * TAPS * B..][..ci_n * TAPS * B];
                let mut acc = [[$setzero(); V]; B];
                for (j, lanes) in acc.iter_mut().enumerate() {
                    *lanes = [$set1(layer.bias[block * B + j]); V];
                }
                for ci in 0..ci_n {
                    for (kh, slot) in slots.iter().enumerate() {
                        let row = &rows[(ci * 3 + slot) * stride + f0..][..V * LANES + 2];
                        for kw in 0..3 {
                            let mut x = [$setzero(); V];
                            for (v, x) in x.iter_mut().enumerate() {
                                // SAFETY: kw + LANES·(v + 1) ≤ LANES·V + 2, the length of `row`.
                                *x = unsafe { $loadu(row.as_ptr().add(kw + v * LANES)) };
                            }
                            let tap = (ci * TAPS + kh * 3 + kw) * B;
                            for (j, lanes) in acc.iter_mut().enumerate() {
                                // SAFETY: (ci·9 + tap)·B + j < C_in·9·B, the length of
                                // `weights` (unchecked: this is the innermost loop).
                                let w = $set1(unsafe { *weights.get_unchecked(tap + j) });
                                for (a, &x) in lanes.iter_mut().zip(&x) {
                                    *a = $fmadd(w, x, *a);
                                }
                            }
                        }
                    }
                }
                // ReLU. MAXPS returns its second operand when either is NaN: NaN passes, as in tract.
                let zero = $setzero();
                for lanes in acc.iter_mut() {
                    for a in lanes.iter_mut() {
                        *a = $max(zero, *a);
                    }
                }
                // The input's own bins `f0 ..` at frame `tt` of channel `c`.
                let at = |c: usize| (c * t + tt) * f + f0;
                match &layer.skip {
                    PackedSkip::None => {}
                    PackedSkip::Identity => {
                        for (j, lanes) in acc.iter_mut().enumerate() {
                            let x = &input[at(block * B + j)..][..V * LANES];
                            for (v, a) in lanes.iter_mut().enumerate() {
                                // SAFETY: LANES·(v + 1) ≤ LANES·V, the length of `x`.
                                let x = unsafe { $loadu(x.as_ptr().add(v * LANES)) };
                                *a = $add(*a, x);
                            }
                        }
                    }
                    PackedSkip::Projection { weights, bias } => {
                        for (j, lanes) in acc.iter_mut().enumerate() {
                            let b = $set1(bias[block * B + j]);
                            for a in lanes.iter_mut() {
                                *a = $add(*a, b);
                            }
                        }
                        let weights = &weights[block * ci_n * B..][..ci_n * B];
                        for ci in 0..ci_n {
                            let x = &input[at(ci)..][..V * LANES];
                            let mut xs = [$setzero(); V];
                            for (v, xv) in xs.iter_mut().enumerate() {
                                // SAFETY: as above.
                                *xv = unsafe { $loadu(x.as_ptr().add(v * LANES)) };
                            }
                            for (lanes, &w) in acc.iter_mut().zip(&weights[ci * B..][..B]) {
                                let w = $set1(w);
                                for (a, &x) in lanes.iter_mut().zip(&xs) {
                                    *a = $fmadd(w, x, *a);
                                }
                            }
                        }
                    }
                }
                for (j, lanes) in acc.iter().enumerate() {
                    let out = &mut output[((block * B + j) * t + tt) * f + f0..][..V * LANES];
                    for (v, a) in lanes.iter().enumerate() {
                        // SAFETY: LANES·(v + 1) ≤ LANES·V, the length of `out`.
                        unsafe { $storeu(out.as_mut_ptr().add(v * LANES), *a) };
                    }
                }
            }
        }
    };
}

simd_kernel!(avx512, "avx512f", 16,
    setzero: _mm512_setzero_ps, set1: _mm512_set1_ps, loadu: _mm512_loadu_ps,
    storeu: _mm512_storeu_ps, fmadd: _mm512_fmadd_ps, max: _mm512_max_ps, add: _mm512_add_ps);
simd_kernel!(avx2, "avx2,fma", 8,
    setzero: _mm256_setzero_ps, set1: _mm256_set1_ps, loadu: _mm256_loadu_ps,
    storeu: _mm256_storeu_ps, fmadd: _mm256_fmadd_ps, max: _mm256_max_ps, add: _mm256_add_ps);

#[cfg(test)]
mod tests {
    use super::*;

    /// The layer in f64, straight from its definition.
    fn reference(
        input: &[f32],
        (ci_n, co_n, t, f): (usize, usize, usize, usize),
        kernel: &[f32],
        bias: &[f32],
        skip: &Skip,
    ) -> Vec<f32> {
        let mut out = vec![0.0; co_n * t * f];
        for o in 0..co_n {
            for tt in 0..t {
                for ff in 0..f {
                    let mut sum = bias[o] as f64;
                    for i in 0..ci_n {
                        for kh in 0..3 {
                            for kw in 0..3 {
                                let r = reflect(tt as isize + kh as isize - 1, t);
                                let q = reflect(ff as isize + kw as isize - 1, f);
                                sum += kernel[(o * ci_n + i) * 9 + kh * 3 + kw] as f64
                                    * input[(i * t + r) * f + q] as f64;
                            }
                        }
                    }
                    let x = |c: usize| input[(c * t + tt) * f + ff] as f64;
                    let skip = match skip {
                        Skip::None => 0.0,
                        Skip::Identity => x(o),
                        Skip::Projection { weights, bias } => {
                            bias[o] as f64
                                + (0..ci_n)
                                    .map(|i| weights[o * ci_n + i] as f64 * x(i))
                                    .sum::<f64>()
                        }
                    };
                    out[(o * t + tt) * f + ff] = (sum.max(0.0) + skip) as f32;
                }
            }
        }
        out
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut state = seed;
        (0..n)
            .map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect()
    }

    /// The instruction sets this CPU has: each is tested (AVX2 too, on an AVX-512 CPU).
    fn supported() -> Vec<Simd> {
        let simds: Vec<Simd> = Simd::ALL.into_iter().filter(|s| s.supported()).collect();
        if simds.is_empty() {
            eprintln!(
                "skipped: this CPU has neither AVX-512F nor AVX2, so tract's convolution runs"
            );
        }
        simds
    }

    #[test]
    fn every_blocking_and_skip_matches_the_definition() {
        // AVX-512: widths 128/64/32/48 select 4×4, 4×4, 8×2 and 4×1 vectors; AVX2: 4×2, 4×2,
        // 4×2, 4×2 and 4×1 (width 40); channels as the encoder's.
        let cases: [(usize, usize, usize, usize, u8); 6] = [
            (1, 16, 7, 128, 0),
            (16, 16, 5, 64, 1),
            (16, 32, 4, 32, 2),
            (32, 32, 2, 48, 1),
            (8, 12, 3, 32, 2),
            (4, 8, 3, 40, 1),
        ];
        for simd in supported() {
            for (ci_n, co_n, t, f, skip) in cases {
                if !f.is_multiple_of(simd.lanes()) {
                    continue;
                }
                let input = values(ci_n * t * f, 1);
                let kernel = values(co_n * ci_n * 9, 2);
                let bias = values(co_n, 3);
                let skip = match skip {
                    0 => Skip::None,
                    1 if ci_n == co_n => Skip::Identity,
                    _ => Skip::Projection {
                        weights: values(co_n * ci_n, 4),
                        bias: values(co_n, 5),
                    },
                };
                let layer =
                    ResidualConv3x3::with_simd(simd, ci_n, co_n, f, &kernel, &bias, skip.clone())
                        .expect("supported layer");
                assert_eq!(layer.simd(), simd);
                let mut output = vec![f32::NAN; co_n * t * f];
                layer.run(&input, t, &mut output).expect("runs");
                let want = reference(&input, (ci_n, co_n, t, f), &kernel, &bias, &skip);
                let worst = output
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max);
                // f32 sums of up to 300 products of values ≤ 0.25: rounding stays far below 1e-5.
                assert!(
                    worst < 1e-5,
                    "{simd:?} {ci_n}→{co_n} ({t}×{f}) {skip:?}: off by {worst}"
                );
            }
        }
    }

    #[test]
    fn a_nan_input_reaches_the_outputs_it_touches() {
        for simd in supported() {
            let (t, f) = (6, 32);
            let layer = ResidualConv3x3::with_simd(
                simd,
                1,
                8,
                f,
                &values(8 * 9, 1),
                &values(8, 2),
                Skip::None,
            )
            .expect("supported");
            let mut input = values(t * f, 3);
            input[2 * f + 5] = f32::NAN;
            let mut output = vec![0.0; 8 * t * f];
            layer.run(&input, t, &mut output).expect("runs");
            for (i, v) in output.iter().enumerate() {
                let (frame, bin) = ((i / f) % t, i % f);
                let touched = (1..=3).contains(&frame) && (4..=6).contains(&bin);
                assert_eq!(
                    v.is_nan(),
                    touched,
                    "{simd:?} channel {}, frame {frame}, bin {bin}",
                    i / (t * f)
                );
            }
        }
    }

    #[test]
    fn unsupported_shapes_and_buffers_are_refused() {
        for simd in supported() {
            let kernel = values(4 * 4 * 9, 1);
            let bias = values(4, 2);
            let new = |ci, co, f, kernel: &[f32], bias: &[f32], skip| {
                ResidualConv3x3::with_simd(simd, ci, co, f, kernel, bias, skip)
            };
            let narrow = new(4, 4, 20, &kernel, &bias, Skip::None);
            assert!(matches!(narrow, Err(Unsupported::Shape(_))), "{simd:?}");
            let empty = new(4, 4, 0, &kernel, &bias, Skip::None);
            assert!(matches!(empty, Err(Unsupported::Shape(_))));
            let odd = new(4, 3, 32, &kernel[..3 * 36], &bias[..3], Skip::None);
            assert!(matches!(odd, Err(Unsupported::Shape(_))));
            let identity = new(2, 4, 32, &kernel[..72], &bias, Skip::Identity);
            assert!(matches!(identity, Err(Unsupported::Shape(_))));
            let layer = new(4, 4, 32, &kernel, &bias, Skip::None).expect("supported");
            let mut out = vec![0.0; 4 * 32];
            assert!(layer.run(&values(4 * 32, 3), 1, &mut out).is_err());
            assert!(layer.run(&values(4 * 64, 3), 2, &mut out).is_err());
        }
    }

    #[test]
    fn the_variable_names_each_instruction_set() {
        for simd in Simd::ALL {
            assert_eq!(
                Simd::ALL.into_iter().find(|s| s.name() == simd.name()),
                Some(simd)
            );
        }
        // An instruction set the CPU lacks is refused, not run.
        for simd in Simd::ALL.into_iter().filter(|s| !s.supported()) {
            let layer = ResidualConv3x3::with_simd(
                simd,
                4,
                4,
                32,
                &values(144, 1),
                &values(4, 2),
                Skip::None,
            );
            assert!(matches!(layer, Err(Unsupported::NoSimd)));
        }
    }
}
