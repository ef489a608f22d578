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
    let axes = Axes::of(records);
    axes.draw(&mut image);
    let mut start = 0;
    for (l, record) in records.iter().enumerate() {
        if start > 0 {
            let x = axes.x_of(start);
            line(
                &mut image,
                (x, TOP as f32),
                (x, axes.bottom()),
                Vec3::splat(0.6),
            );
        }
        axes.draw_level(&mut image, record, start, COLOURS[l % COLOURS.len()]);
        start += record.losses.len();
    }
    image
}

/// The plot's scales: iterations 0 … total − 1 across, the losses' range [low, high] up.
struct Axes {
    iterations: usize,
    low: f64,
    high: f64,
}

impl Axes {
    /// Axes spanning every level's iterations and every finite loss and evaluation.
    fn of(records: &[LevelRecord]) -> Self {
        let (low, high) = records
            .iter()
            .flat_map(|r| r.losses.iter().chain(r.evaluations.iter().map(|e| &e.1)))
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let (low, high) = if low < high {
            (low, high)
        } else {
            (low - 1.0, low + 1.0)
        };
        Self {
            iterations: records.iter().map(|r| r.losses.len()).sum(),
            low,
            high,
        }
    }

    fn bottom(&self) -> f32 {
        (HEIGHT - BOTTOM) as f32
    }

    fn x_of(&self, i: usize) -> f32 {
        let total = self.iterations.max(2);
        LEFT as f32 + (WIDTH - LEFT - RIGHT) as f32 * i as f32 / (total - 1) as f32
    }

    fn y_of(&self, v: f64) -> f32 {
        let share = ((v - self.low) / (self.high - self.low)) as f32;
        TOP as f32 + (HEIGHT - TOP - BOTTOM) as f32 * (1.0 - share)
    }

    /// The two axes and their labels: the loss range on the left, the iterations below.
    fn draw(&self, image: &mut Image) {
        let bottom = self.bottom();
        let corner = (LEFT as f32, bottom);
        line(image, (LEFT as f32, TOP as f32), corner, Vec3::ZERO);
        line(image, corner, ((WIDTH - RIGHT) as f32, bottom), Vec3::ZERO);
        text(image, 4, TOP as i64, &format!("{:.3e}", self.high));
        text(image, 4, bottom as i64 - 10, &format!("{:.3e}", self.low));
        text(image, LEFT as i64, bottom as i64 + 12, "0");
        let last = format!("{}", self.iterations);
        let x = (WIDTH - RIGHT) as i64 - 8 * last.len() as i64;
        text(image, x, bottom as i64 + 12, &last);
    }

    /// One level from iteration `start`: every iteration's loss as a light line, the
    /// evaluations as a thick line with markers.
    fn draw_level(&self, image: &mut Image, record: &LevelRecord, start: usize, colour: Vec3) {
        let light = colour * 0.35 + Vec3::splat(0.65);
        for (k, pair) in record.losses.windows(2).enumerate() {
            let from = (self.x_of(start + k), self.y_of(pair[0]));
            line(
                image,
                from,
                (self.x_of(start + k + 1), self.y_of(pair[1])),
                light,
            );
        }
        let last = record.losses.len().saturating_sub(1);
        let points: Vec<(f32, f32)> = record
            .evaluations
            .iter()
            .map(|&(m, v)| (self.x_of(start + m.min(last)), self.y_of(v)))
            .collect();
        for pair in points.windows(2) {
            for offset in [-1.0, 0.0, 1.0] {
                let shifted = |(x, y): (f32, f32)| (x, y + offset);
                line(image, shifted(pair[0]), shifted(pair[1]), colour * 0.7);
            }
        }
        for &(x, y) in &points {
            square(image, x, y, colour * 0.7);
        }
    }
}
