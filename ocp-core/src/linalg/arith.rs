//! The three builds of the dense kernels, chosen at run time:
//!
//! - **portable**: `a * b + c` on the baseline instruction set of the target (SSE2 on
//!   x86-64);
//! - **wide** (x86-64 with AVX2, the default there): the same code compiled with AVX2
//!   enabled and taller register tiles; the same operations in the same order, so its results
//!   are bitwise those of the portable build;
//! - **fused** (x86-64 with AVX2 and FMA, on request): `mul_add` for every multiply-add, one
//!   rounding instead of two. The fastest, but its results differ from the other two in
//!   rounding, and the closed loops amplify rounding (docs/performance.md, session 9).
//!
//! One binary runs on every x86-64 machine and uses the wider units where they exist (a build
//! with `-C target-cpu=native` would not run on an older machine). Each public kernel is
//! written once, generic over [`MulAdd`], and [`dispatch!`] makes the public function that
//! picks the build. [`set_kernels`] or the environment variable `OCP_KERNELS`
//! (`portable`, `wide`, `fused`) chooses one.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{__m256d, _mm256_add_pd, _mm256_fmadd_pd, _mm256_mul_pd};
use std::sync::atomic::{AtomicU8, Ordering};

/// How a build multiplies and adds.
pub(super) trait MulAdd {
    /// Rows of the largest register tile.
    const TALL: usize;
    /// `a * b + c`.
    fn madd(a: f64, b: f64, c: f64) -> f64;

    /// `y + a[0] s[0] + a[1] s[1] + a[2] s[2] + a[3] s[3]`, in pairs (the order the kernels
    /// had before the fused build existed, so the unfused builds keep their results).
    #[inline(always)]
    fn madd4(y: f64, a: [f64; 4], s: [f64; 4]) -> f64 {
        y + ((a[0] * s[0] + a[1] * s[1]) + (a[2] * s[2] + a[3] * s[3]))
    }

    /// Whether this build runs with AVX2 enabled, so that its kernels may take the paths
    /// written with 256-bit intrinsics (which must not run in the portable build).
    const AVX: bool = false;

    /// Whether this build also has FMA enabled (the fused build).
    const FMA: bool = false;

    /// [`MulAdd::madd`] on four lanes.
    ///
    /// # Safety
    /// The CPU supports AVX2 (call only when [`MulAdd::AVX`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn vmadd(a: __m256d, b: __m256d, c: __m256d) -> __m256d {
        _mm256_add_pd(_mm256_mul_pd(a, b), c)
    }

    /// [`MulAdd::madd4`] on four lanes.
    ///
    /// # Safety
    /// As [`MulAdd::vmadd`].
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn vmadd4(y: __m256d, a: [__m256d; 4], s: [__m256d; 4]) -> __m256d {
        let (m0, m1) = (_mm256_mul_pd(a[0], s[0]), _mm256_mul_pd(a[1], s[1]));
        let (m2, m3) = (_mm256_mul_pd(a[2], s[2]), _mm256_mul_pd(a[3], s[3]));
        _mm256_add_pd(
            y,
            _mm256_add_pd(_mm256_add_pd(m0, m1), _mm256_add_pd(m2, m3)),
        )
    }
}

/// Separate multiply and add (the baseline instruction set).
pub(super) struct Unfused;

impl MulAdd for Unfused {
    const TALL: usize = 4;
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// AVX2 without fused multiply-adds: wider registers, the portable build's rounding.
pub(super) struct Wide;

impl MulAdd for Wide {
    const TALL: usize = 8;
    const AVX: bool = true;
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// One rounding per multiply-add (compiled only where FMA is enabled: elsewhere `mul_add`
/// is a library call).
pub(super) struct Fused;

impl MulAdd for Fused {
    const TALL: usize = 8;
    const AVX: bool = true;
    const FMA: bool = true;
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }

    #[inline(always)]
    fn madd4(y: f64, a: [f64; 4], s: [f64; 4]) -> f64 {
        a[3].mul_add(
            s[3],
            a[2].mul_add(s[2], a[1].mul_add(s[1], a[0].mul_add(s[0], y))),
        )
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn vmadd(a: __m256d, b: __m256d, c: __m256d) -> __m256d {
        _mm256_fmadd_pd(a, b, c)
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn vmadd4(y: __m256d, a: [__m256d; 4], s: [__m256d; 4]) -> __m256d {
        let y = _mm256_fmadd_pd(a[0], s[0], y);
        let y = _mm256_fmadd_pd(a[1], s[1], y);
        let y = _mm256_fmadd_pd(a[2], s[2], y);
        _mm256_fmadd_pd(a[3], s[3], y)
    }
}

/// Which build of the kernels runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernels {
    /// The baseline instruction set everywhere.
    Portable,
    /// AVX2 where the CPU has it (else portable), bitwise the portable build's results: the
    /// default.
    Wide,
    /// AVX2 and fused multiply-adds where the CPU has both (else as [`Kernels::Wide`]):
    /// fastest, different rounding.
    Fused,
}

/// 0: not decided yet, 1: portable, 2: fused, 3: wide.
static ACTIVE: AtomicU8 = AtomicU8::new(0);

pub(super) const PORTABLE: u8 = 1;
pub(super) const FUSED: u8 = 2;
pub(super) const WIDE: u8 = 3;

fn available(kernels: Kernels) -> u8 {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        let fma = std::arch::is_x86_feature_detected!("fma");
        match kernels {
            Kernels::Portable => PORTABLE,
            Kernels::Wide if avx2 => WIDE,
            Kernels::Fused if avx2 && fma => FUSED,
            Kernels::Fused if avx2 => WIDE,
            _ => PORTABLE,
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = kernels;
        PORTABLE
    }
}

/// The build `OCP_KERNELS` asks for (`portable`, `wide` or `fused`), else the default. Any
/// other value (one that is not Unicode too) is named on standard error, once a process, and
/// the default taken.
fn detect() -> u8 {
    let wanted = match std::env::var_os("OCP_KERNELS") {
        None => Kernels::Wide,
        Some(raw) => match raw.to_string_lossy().trim().to_ascii_lowercase().as_str() {
            "portable" => Kernels::Portable,
            "fused" => Kernels::Fused,
            "wide" | "" => Kernels::Wide,
            _ => {
                // Threads that race into the first choice each detect: warn once.
                static WARNED: std::sync::Once = std::sync::Once::new();
                WARNED.call_once(|| {
                    eprintln!(
                        "warning: OCP_KERNELS={raw:?} is not one of portable, wide, fused: using the default (wide where the CPU has AVX2, else portable)"
                    )
                });
                Kernels::Wide
            }
        },
    };
    available(wanted)
}

/// Chooses the kernels' build for the whole process (threads included), falling back to
/// what the CPU supports. Switch before a computation, not in the middle of one: the fused
/// build rounds differently.
pub fn set_kernels(kernels: Kernels) {
    ACTIVE.store(available(kernels), Ordering::Relaxed);
}

/// The build in use (what [`set_kernels`] or `OCP_KERNELS` chose, after the CPU's check).
pub fn active_kernels() -> Kernels {
    match active() {
        FUSED => Kernels::Fused,
        WIDE => Kernels::Wide,
        _ => Kernels::Portable,
    }
}

/// The build in use: one load once chosen (inlined into every kernel's dispatch), the choice
/// itself out of line.
#[inline(always)]
pub(super) fn active() -> u8 {
    match ACTIVE.load(Ordering::Relaxed) {
        0 => choose_active(),
        v => v,
    }
}

/// The first call's choice ([`active`]): `OCP_KERNELS` or the CPU's best build.
#[cold]
#[inline(never)]
fn choose_active() -> u8 {
    // A `set_kernels` from another thread in the meantime wins.
    let v = detect();
    match ACTIVE.compare_exchange(0, v, Ordering::Relaxed, Ordering::Relaxed) {
        Ok(_) => v,
        Err(set) => set,
    }
}

/// Defines a kernel from its generic body `$imp::<M>`: the function runs the chosen build,
/// the wide and fused ones compiled with AVX2 (and FMA) enabled for everything
/// `#[inline(always)]` inlined into them. Where the whole crate is built for AVX2 (the
/// workspace's x86-64-v3 default) the wide body is inlined into the function itself: the
/// same code, one call and its register saves fewer per kernel call (3-4 % of the
/// interior-point and Riccati drivers' instructions, docs/performance.md, session 21).
macro_rules! dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? => $imp:ident) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                /// # Safety
                /// The CPU supports AVX2 and FMA.
                #[target_feature(enable = "avx2,fma")]
                unsafe fn fused($($arg: $ty),*) $(-> $ret)? {
                    $imp::<$crate::linalg::arith::Fused>($($arg),*)
                }
                /// # Safety
                /// The CPU supports AVX2.
                #[cfg(not(target_feature = "avx2"))]
                #[target_feature(enable = "avx2")]
                unsafe fn wide($($arg: $ty),*) $(-> $ret)? {
                    $imp::<$crate::linalg::arith::Wide>($($arg),*)
                }
                match $crate::linalg::arith::active() {
                    // Compiled for AVX2 anyway (the workspace's x86-64-v3 build): the wide
                    // body inlined here, without the call through the wrapper.
                    #[cfg(target_feature = "avx2")]
                    $crate::linalg::arith::WIDE => {
                        return $imp::<$crate::linalg::arith::Wide>($($arg),*);
                    }
                    // SAFETY: detection found AVX2.
                    #[cfg(not(target_feature = "avx2"))]
                    $crate::linalg::arith::WIDE => return unsafe { wide($($arg),*) },
                    // SAFETY: detection found AVX2 and FMA.
                    $crate::linalg::arith::FUSED => return unsafe { fused($($arg),*) },
                    _ => {}
                }
            }
            $imp::<$crate::linalg::arith::Unfused>($($arg),*)
        }
    };
}
pub(super) use dispatch;
