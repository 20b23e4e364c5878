//! How fast can the expected-map kernel's table look-ups go? Times, on synthetic tiles
//! held in cache, the inner step of `emslam_core::expected`: for every cell of each
//! distinct tile at one index, add that tile's weighted centred probability of the
//! cell's value to the cell's sum.
//!
//! * `scalar-ref`: the kernel's way: chunks of 8 cells equal to the first tile's only
//!   add to a per-chunk weight; the others take 8 scalar look-ups of `f64`.
//! * `scalar-all`: 8 scalar look-ups for every chunk, no comparison.
//! * `vbmi`: 64 cells per instruction with AVX-512 VBMI byte permutes over the 256-entry
//!   table, split into six byte planes of a 48-bit fixed-point value and summed per plane
//!   in `u16` (exact: integer sums do not depend on their order).
//! * `bw`: the same with AVX-512BW word permutes (what pulp offers safely): 32 cells per
//!   instruction, three 16-bit planes split into six byte sums.
//!
//! The permute passes leave out what a kernel built on them would add (combining the
//! planes into one sum per cell, and keeping track of the cells where every tile
//! agrees), so their figures are a lower bound on their cost.
//!
//! Run: `cargo run --release --target-dir /tmp/permute-lookups -- [TILES DIFFERING]`
//! (default: the fr-clinic-like and intel-like shapes). Needs AVX-512 VBMI.

use std::arch::x86_64::*;
use std::time::Instant;

const CELLS: usize = 4096;
const PLANES: usize = 6;

type Cells = [i8; CELLS];

fn scalar_all(tiles: &[Cells], tables: &[[f64; 256]], acc: &mut [f64; CELLS]) {
    for (t, tab) in tiles.iter().zip(tables) {
        for (a, &v) in acc.iter_mut().zip(t.iter()) {
            *a += tab[v as u8 as usize];
        }
    }
}

fn scalar_ref(
    tiles: &[Cells],
    tables: &[[f64; 256]],
    acc: &mut [f64; CELLS],
    on_reference: &mut [f64; CELLS / 8],
) {
    let (reference, _) = tiles[0].as_chunks::<8>();
    for (t, tab) in tiles[1..].iter().zip(&tables[1..]) {
        let (chunks, _) = t.as_chunks::<8>();
        for (k, (chunk, r)) in chunks.iter().zip(reference).enumerate() {
            if chunk == r {
                on_reference[k] += tab[1];
                continue;
            }
            for (l, &v) in chunk.iter().enumerate() {
                acc[k * 8 + l] += tab[v as u8 as usize];
            }
        }
    }
}

/// # Safety
/// The processor must have AVX-512F, BW and VBMI.
#[target_feature(enable = "avx512f,avx512bw,avx512vbmi")]
unsafe fn vbmi(tiles: &[Cells], planes: &[[[u8; 256]; PLANES]], acc: &mut [[u16; CELLS]; PLANES]) {
    // Plain loops over raw pointers: a closure here would not inherit the target
    // features.
    unsafe {
        for (t, tab) in tiles.iter().zip(planes) {
            let mut table = [[_mm512_setzero_si512(); 4]; PLANES];
            for (registers, bytes) in table.iter_mut().zip(tab) {
                for (q, r) in registers.iter_mut().enumerate() {
                    *r = _mm512_loadu_si512(bytes.as_ptr().add(64 * q).cast());
                }
            }
            for row in 0..CELLS / 64 {
                let index = _mm512_loadu_si512(t.as_ptr().add(64 * row).cast());
                let high = _mm512_movepi8_mask(index);
                for p in 0..PLANES {
                    let low_half = _mm512_permutex2var_epi8(table[p][0], index, table[p][1]);
                    let high_half = _mm512_permutex2var_epi8(table[p][2], index, table[p][3]);
                    let bytes = _mm512_mask_blend_epi8(high, low_half, high_half);
                    let first = _mm512_cvtepu8_epi16(_mm512_castsi512_si256(bytes));
                    let second = _mm512_cvtepu8_epi16(_mm512_extracti64x4_epi64::<1>(bytes));
                    let sums = acc[p].as_mut_ptr().add(64 * row);
                    let a = _mm512_loadu_si512(sums.cast());
                    let b = _mm512_loadu_si512(sums.add(32).cast());
                    _mm512_storeu_si512(sums.cast(), _mm512_add_epi16(a, first));
                    _mm512_storeu_si512(sums.add(32).cast(), _mm512_add_epi16(b, second));
                }
            }
        }
    }
}

/// # Safety
/// The processor must have AVX-512F and BW.
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn bw(tiles: &[Cells], planes: &[[[u16; 256]; 3]], acc: &mut [[u16; CELLS]; PLANES]) {
    let low_byte = _mm512_set1_epi16(0xff);
    for (t, tab) in tiles.iter().zip(planes) {
        let mut table = [[_mm512_setzero_si512(); 8]; 3];
        for (registers, words) in table.iter_mut().zip(tab) {
            for (q, r) in registers.iter_mut().enumerate() {
                *r = unsafe { _mm512_loadu_si512(words[32 * q..].as_ptr().cast()) };
            }
        }
        for half in 0..CELLS / 32 {
            let bytes = unsafe { _mm256_loadu_si256(t[32 * half..].as_ptr().cast()) };
            let index = _mm512_cvtepu8_epi16(bytes);
            let bit6 = _mm512_test_epi16_mask(index, _mm512_set1_epi16(64));
            let bit7 = _mm512_test_epi16_mask(index, _mm512_set1_epi16(128));
            for (p, plane) in table.iter().enumerate() {
                let a = _mm512_permutex2var_epi16(plane[0], index, plane[1]);
                let b = _mm512_permutex2var_epi16(plane[2], index, plane[3]);
                let c = _mm512_permutex2var_epi16(plane[4], index, plane[5]);
                let d = _mm512_permutex2var_epi16(plane[6], index, plane[7]);
                let ab = _mm512_mask_blend_epi16(bit6, a, b);
                let cd = _mm512_mask_blend_epi16(bit6, c, d);
                let words = _mm512_mask_blend_epi16(bit7, ab, cd);
                let parts = [
                    _mm512_and_si512(words, low_byte),
                    _mm512_srli_epi16::<8>(words),
                ];
                for (j, part) in parts.into_iter().enumerate() {
                    let sums = &mut acc[2 * p + j][32 * half..32 * half + 32];
                    unsafe {
                        let s = _mm512_loadu_si512(sums.as_ptr().cast());
                        _mm512_storeu_si512(sums.as_mut_ptr().cast(), _mm512_add_epi16(s, part));
                    }
                }
            }
        }
    }
}

/// `tiles` copies of one random tile; in each copy after the first, a share
/// `differing` of the chunks is rewritten in 5 of its 8 cells (on real logs a
/// differing chunk differs in 4.9–5.5 cells).
fn synthetic(tiles: usize, differing: f64) -> Vec<Cells> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let value = |r: u64| ((r % 233) as i32 - 116) as i8;
    let base: Cells = std::array::from_fn(|_| value(next()));
    (0..tiles)
        .map(|g| {
            let mut t = base;
            if g == 0 {
                return t;
            }
            for chunk in t.chunks_mut(8) {
                if (next() % 1000) as f64 / 1000.0 < differing {
                    for c in chunk.iter_mut() {
                        if next() % 8 < 5 {
                            *c = value(next());
                        }
                    }
                }
            }
            t
        })
        .collect()
}

/// Nanoseconds per (cell, distinct tile) of `pass`, best of five rounds.
fn time(tiles: usize, mut pass: impl FnMut()) -> f64 {
    const REPS: usize = 2000;
    (0..5)
        .map(|_| {
            let started = Instant::now();
            for _ in 0..REPS {
                pass();
            }
            started.elapsed().as_secs_f64() / (REPS * tiles * CELLS) as f64 * 1e9
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    assert!(
        is_x86_feature_detected!("avx512vbmi") && is_x86_feature_detected!("avx512bw"),
        "this measurement needs AVX-512 VBMI and BW"
    );
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("a number"))
        .collect();
    let shapes: Vec<(usize, f64)> = match args[..] {
        [tiles, differing] => vec![(tiles as usize, differing)],
        _ => vec![(12, 0.68), (17, 0.33)],
    };
    println!("ns per (cell, distinct tile)");
    println!("tiles differing scalar-ref scalar-all  vbmi    bw");
    for (k, differing) in shapes {
        let tiles = synthetic(k, differing);
        // The values do not matter for the timing, only the table shapes.
        let tables: Vec<[f64; 256]> = (0..k)
            .map(|g| std::array::from_fn(|v| (g * 256 + v) as f64 * 1e-6))
            .collect();
        let bytes: Vec<[[u8; 256]; PLANES]> = (0..k)
            .map(|g| std::array::from_fn(|p| std::array::from_fn(|v| (g * 31 + v * 7 + p) as u8)))
            .collect();
        let words: Vec<[[u16; 256]; 3]> = (0..k)
            .map(|g| std::array::from_fn(|p| std::array::from_fn(|v| (g * 31 + v * 7 + p) as u16)))
            .collect();
        let mut acc = Box::new([0.0f64; CELLS]);
        let mut on_reference = Box::new([0.0f64; CELLS / 8]);
        let mut planes = Box::new([[0u16; CELLS]; PLANES]);
        // `black_box` on the inputs of every pass, so that nothing is hoisted out of the
        // repetitions (the permutes do not depend on the sums).
        use std::hint::black_box as opaque;
        let reference = time(k, || {
            scalar_ref(opaque(&tiles), opaque(&tables), &mut acc, &mut on_reference)
        });
        let all = time(k, || scalar_all(opaque(&tiles), opaque(&tables), &mut acc));
        // SAFETY: the features were checked above.
        let permutes = time(k, || unsafe {
            vbmi(opaque(&tiles), opaque(&bytes), &mut planes)
        });
        // SAFETY: as above.
        let words_ns = time(k, || unsafe {
            bw(opaque(&tiles), opaque(&words), &mut planes)
        });
        println!("{k:5} {differing:9.2} {reference:10.3} {all:10.3} {permutes:5.3} {words_ns:5.3}");
        // Keep the sums observable so that no pass is optimised away.
        std::hint::black_box((&acc, &on_reference, &planes));
    }
}
