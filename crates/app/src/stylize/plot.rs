//! `loss.png`: the loss of every iteration, one light colour per level (each iteration sees its
//! own random view, so this curve is noisy), and the loss on the level's fixed evaluation views
//! as a thick line with square markers (comparable along a level: the descent), with the level
//! boundaries, the loss range and the iteration count printed in a small bitmap font.

use glam::Vec3;
use meshstyle_gpu::Image;

use super::optimize::LevelRecord;

const WIDTH: u32 = 720;
const HEIGHT: u32 = 360;
const LEFT: u32 = 80;
const RIGHT: u32 = 20;
const TOP: u32 = 20;
const BOTTOM: u32 = 40;

/// One colour per level, cycling.
const COLOURS: [Vec3; 6] = [
    Vec3::new(0.12, 0.47, 0.71),
    Vec3::new(1.0, 0.5, 0.05),
    Vec3::new(0.17, 0.63, 0.17),
    Vec3::new(0.84, 0.15, 0.16),
    Vec3::new(0.58, 0.4, 0.74),
    Vec3::new(0.55, 0.34, 0.29),
];

/// 3 × 5 glyphs, one row of 3 bits per line, for digits and ". e - +".
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        'e' => [0, 7, 7, 4, 7],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        _ => [0; 5],
    }
}

fn put(image: &mut Image, x: i64, y: i64, colour: Vec3) {
    if x >= 0 && y >= 0 && (x as u32) < image.width && (y as u32) < image.height {
        let i = (y as u32 * image.width + x as u32) as usize;
        image.pixels[i] = colour;
    }
}

/// Draws `text` with its top-left corner at (x, y), each font pixel 2 × 2.
fn text(image: &mut Image, x: i64, y: i64, text: &str) {
    for (k, c) in text.chars().enumerate() {
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        put(
                            image,
                            x + 8 * k as i64 + 2 * col + dx,
                            y + 2 * row as i64 + dy,
                            Vec3::ZERO,
                        );
                    }
                }
            }
        }
    }
}

/// A filled 5 × 5 square centred at (x, y).
fn square(image: &mut Image, x: f32, y: f32, colour: Vec3) {
    for dy in -2..=2 {
        for dx in -2..=2 {
            put(image, x.round() as i64 + dx, y.round() as i64 + dy, colour);
        }
    }
}

fn line(image: &mut Image, (x0, y0): (f32, f32), (x1, y1): (f32, f32), colour: Vec3) {
    let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
    for s in 0..=steps {
        let t = s as f32 / steps as f32;
        put(
            image,
            (x0 + t * (x1 - x0)).round() as i64,
            (y0 + t * (y1 - y0)).round() as i64,
            colour,
        );
    }
}

/// Plots every level's iteration losses and evaluation losses.
pub fn loss_plot(records: &[LevelRecord]) -> Image {
    let mut image = Image::filled(WIDTH, HEIGHT, Vec3::ONE);
    let all: Vec<f64> = records
        .iter()
        .flat_map(|r| r.losses.iter().chain(r.evaluations.iter().map(|e| &e.1)))
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let iterations: usize = records.iter().map(|r| r.losses.len()).sum();
    let total = iterations.max(2);
    let (low, high) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (low, high) = if low < high {
        (low, high)
    } else {
        (low - 1.0, low + 1.0)
    };
    let (plot_w, plot_h) = (
        (WIDTH - LEFT - RIGHT) as f32,
        (HEIGHT - TOP - BOTTOM) as f32,
    );
    let x_of = |i: usize| LEFT as f32 + plot_w * i as f32 / (total - 1) as f32;
    let y_of = |v: f64| TOP as f32 + plot_h * (1.0 - ((v - low) / (high - low)) as f32);
    let grey = Vec3::splat(0.6);
    let bottom = (HEIGHT - BOTTOM) as f32;
    line(
        &mut image,
        (LEFT as f32, TOP as f32),
        (LEFT as f32, bottom),
        Vec3::ZERO,
    );
    line(
        &mut image,
        (LEFT as f32, bottom),
        ((WIDTH - RIGHT) as f32, bottom),
        Vec3::ZERO,
    );
    let mut start = 0;
    for (l, record) in records.iter().enumerate() {
        if start > 0 {
            line(
                &mut image,
                (x_of(start), TOP as f32),
                (x_of(start), bottom),
                grey,
            );
        }
        let colour = COLOURS[l % COLOURS.len()];
        let light = colour * 0.35 + Vec3::splat(0.65);
        for (k, pair) in record.losses.windows(2).enumerate() {
            line(
                &mut image,
                (x_of(start + k), y_of(pair[0])),
                (x_of(start + k + 1), y_of(pair[1])),
                light,
            );
        }
        let points: Vec<(f32, f32)> = record
            .evaluations
            .iter()
            .map(|&(m, v)| {
                (
                    x_of(start + m.min(record.losses.len().saturating_sub(1))),
                    y_of(v),
                )
            })
            .collect();
        for pair in points.windows(2) {
            for offset in [-1.0, 0.0, 1.0] {
                let shifted = |(x, y): (f32, f32)| (x, y + offset);
                line(&mut image, shifted(pair[0]), shifted(pair[1]), colour * 0.7);
            }
        }
        for &(x, y) in &points {
            square(&mut image, x, y, colour * 0.7);
        }
        start += record.losses.len();
    }
    text(&mut image, 4, TOP as i64, &format!("{high:.3e}"));
    text(&mut image, 4, bottom as i64 - 10, &format!("{low:.3e}"));
    text(&mut image, LEFT as i64, bottom as i64 + 12, "0");
    let last = format!("{iterations}");
    text(
        &mut image,
        (WIDTH - RIGHT) as i64 - 8 * last.len() as i64,
        bottom as i64 + 12,
        &last,
    );
    image
}
