//! Exactness of ray casting, and the bucketed caster against brute force.

use emslam_sim::world::{Circle, Segment, World};
use emslam_sim::{BUILTIN_WORLDS, builtin};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

fn point(range: f64) -> impl Strategy<Value = [f64; 2]> {
    (-range..range, -range..range).prop_map(|(x, y)| [x, y])
}

fn segment() -> impl Strategy<Value = Segment> {
    (point(10.0), point(10.0)).prop_map(|(a, b)| Segment::new(a, b))
}

fn circle() -> impl Strategy<Value = Circle> {
    (point(10.0), 0.05..4.0f64).prop_map(|(c, r)| Circle::new(c, r))
}

fn unit(theta: f64) -> [f64; 2] {
    [theta.cos(), theta.sin()]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The bucketed caster returns exactly what testing every primitive returns,
    /// for rays starting inside, on and outside the world, with any bucket size.
    #[test]
    fn bucketed_equals_brute_force(
        segments in prop::collection::vec(segment(), 0..40),
        circles in prop::collection::vec(circle(), 0..6),
        bucket in prop::option::of(0.1..5.0f64),
        rays in prop::collection::vec((point(16.0), -4.0..4.0f64, 0.0..40.0f64), 1..40),
    ) {
        let world = World::with_bucket_size(segments, circles, bucket).unwrap();
        for (origin, theta, max_range) in rays {
            let dir = unit(theta);
            prop_assert_eq!(
                world.cast(origin, dir, max_range),
                world.cast_brute_force(origin, dir, max_range),
                "origin {:?} θ {} range {}", origin, theta, max_range
            );
        }
    }

    /// A ray aimed at a point of a segment hits it at exactly that distance.
    #[test]
    fn ray_segment_is_exact(seg in segment(), u in 0.0..=1.0f64, origin in point(20.0)) {
        let p = [seg.a[0] + u * (seg.b[0] - seg.a[0]), seg.a[1] + u * (seg.b[1] - seg.a[1])];
        let d = [p[0] - origin[0], p[1] - origin[1]];
        let expected = d[0].hypot(d[1]);
        // Skip rays nearly along the segment, where "the point aimed at" is ill-posed.
        let e = [seg.b[0] - seg.a[0], seg.b[1] - seg.a[1]];
        let sin = (d[0] * e[1] - d[1] * e[0]).abs() / (expected * e[0].hypot(e[1]));
        prop_assume!(expected > 1e-3 && sin > 1e-3);
        let world = World::new(vec![seg], vec![]).unwrap();
        let hit = world.cast(origin, d, 100.0);
        prop_assert!(hit.is_some(), "missed {:?} from {:?}", p, origin);
        prop_assert!((hit.unwrap() - expected).abs() <= 1e-9 * (1.0 + expected));
    }

    /// A ray aimed at a visible point of a circle, from outside, or at any point,
    /// from inside, hits it at exactly that distance.
    #[test]
    fn ray_circle_is_exact(c in circle(), phi in -4.0..4.0f64, origin in point(20.0)) {
        let n = unit(phi);
        let p = [c.center[0] + c.radius * n[0], c.center[1] + c.radius * n[1]];
        let d = [p[0] - origin[0], p[1] - origin[1]];
        let expected = d[0].hypot(d[1]);
        let oc = (origin[0] - c.center[0]).hypot(origin[1] - c.center[1]);
        let inside = oc < c.radius * (1.0 - 1e-6);
        // From outside only points facing the origin are the first hit.
        let facing = (origin[0] - p[0]) * n[0] + (origin[1] - p[1]) * n[1];
        prop_assume!(expected > 1e-3 && (inside || facing > 1e-3 * expected));
        let world = World::new(vec![], vec![c]).unwrap();
        let hit = world.cast(origin, d, 100.0);
        prop_assert!(hit.is_some());
        prop_assert!((hit.unwrap() - expected).abs() <= 1e-9 * (1.0 + expected),
            "{} vs {}", hit.unwrap(), expected);
    }
}

/// Built-in worlds agree with brute force on random rays from anywhere in them.
#[test]
fn builtin_worlds_agree_with_brute_force() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    for name in BUILTIN_WORLDS {
        let world = builtin(name).unwrap();
        let b = world.bounds();
        for _ in 0..20_000 {
            let origin = [
                rng.random_range(b.min[0] - 2.0..b.max[0] + 2.0),
                rng.random_range(b.min[1] - 2.0..b.max[1] + 2.0),
            ];
            let dir = unit(rng.random_range(-4.0..4.0));
            let range = rng.random_range(0.0..40.0);
            assert_eq!(
                world.cast(origin, dir, range),
                world.cast_brute_force(origin, dir, range),
                "{name}: origin {origin:?} dir {dir:?} range {range}"
            );
        }
    }
}

/// An image world: walls on pixel borders, which are also bucket borders, and
/// exact distances to them.
#[test]
fn image_world_is_exact_and_agrees_with_brute_force() {
    // 40×30 pixels of 0.1 m: a dark frame one pixel thick and a dark 4×4 block.
    let (w, h) = (40, 30);
    let mut px = vec![255u8; w * h];
    for row in 0..h {
        for col in 0..w {
            let frame = row == 0 || col == 0 || row == h - 1 || col == w - 1;
            let block = (20..24).contains(&col) && (10..14).contains(&row);
            if frame || block {
                px[row * w + col] = 0;
            }
        }
    }
    let world = World::from_occupancy_image(w, h, &px, 0.1, [-2.0, -1.0]).unwrap();
    // Merged runs: the frame has 4 outer and 4 inner walls, the block 4.
    assert_eq!(world.segments().len(), 12);
    // The frame's inner faces are at x = -1.9, x = 1.9, y = -0.9, y = 1.9; the
    // block (columns 20..24, rows 10..14 from the top) spans x in [0, 0.4] and
    // y in [0.6, 1.0].
    let origin = [-1.45, 0.45];
    let west = world.cast(origin, [-1.0, 0.0], 10.0).unwrap();
    assert!((west - 0.45).abs() < 1e-12, "{west}");
    let north = world.cast(origin, [0.0, 1.0], 10.0).unwrap();
    assert!((north - 1.45).abs() < 1e-12, "{north}");
    let east = world.cast(origin, [1.0, 0.0], 10.0).unwrap();
    assert!((east - 3.35).abs() < 1e-12, "{east}");
    let to_block = world.cast([-1.45, 0.75], [1.0, 0.0], 10.0).unwrap();
    assert!((to_block - 1.45).abs() < 1e-12, "{to_block}");
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    for _ in 0..20_000 {
        // Origins on the pixel lattice too, the hardest case for the bucket walk.
        let origin = [
            -2.0 + rng.random_range(0..=40) as f64 * 0.1,
            -1.0 + rng.random_range(0..=30) as f64 * 0.1,
        ];
        let dir = unit(rng.random_range(0..16) as f64 * std::f64::consts::FRAC_PI_8);
        assert_eq!(
            world.cast(origin, dir, 30.0),
            world.cast_brute_force(origin, dir, 30.0),
            "origin {origin:?} dir {dir:?}"
        );
    }
}

/// The image file readers feed the same world as the pixel constructor.
#[test]
fn image_files_make_the_same_world() {
    let dir = std::env::temp_dir().join(format!("emslam-sim-world-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let px: Vec<u8> = (0..12).map(|i| if i % 4 == 3 { 0 } else { 255 }).collect();
    let pgm = dir.join("map.pgm");
    let mut bytes = b"P5\n4 3\n255\n".to_vec();
    bytes.extend_from_slice(&px);
    std::fs::write(&pgm, bytes).unwrap();
    let png_path = dir.join("map.png");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&png_path).unwrap());
        let mut enc = png::Encoder::new(f, 4, 3);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&px).unwrap();
    }
    let direct = World::from_occupancy_image(4, 3, &px, 0.5, [1.0, 2.0]).unwrap();
    for file in [&pgm, &png_path] {
        let w = World::from_image_file(file, 0.5, [1.0, 2.0]).unwrap();
        assert_eq!(w.segments(), direct.segments(), "{}", file.display());
    }
    assert!(World::from_image_file(&dir.join("missing.png"), 0.5, [0.0, 0.0]).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}
