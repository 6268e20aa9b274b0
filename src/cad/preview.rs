//! Preview pictures of the printed parts for the docs: a small software renderer (orthographic
//! view from above and in front, z-buffer, flat shading, creases and outlines drawn) that turns
//! meshes into a PNG-ready image: each part alone, and the kit put together
//! ([`super::assembly`]). No OpenGL is needed, so it runs on a headless machine and in CI.

use image::{Rgb, RgbImage};

use super::mesh::TriMesh;

/// Background of the pictures.
pub const BACKGROUND: Rgb<u8> = Rgb([255, 255, 255]);
/// Base colour of the part (a PETG orange).
pub const PART: [f32; 3] = [236.0, 122.0, 40.0];

/// View direction: azimuth and elevation in degrees.
const AZIMUTH_DEG: f32 = -35.0;
const ELEVATION_DEG: f32 = 30.0;

/// Rotates a point into view coordinates: x right, y up on the screen, z towards the viewer.
fn to_view(p: [f32; 3]) -> [f32; 3] {
    let (a, e) = (AZIMUTH_DEG.to_radians(), ELEVATION_DEG.to_radians());
    // Turn about z (azimuth), then tilt about x (elevation).
    let x = p[0] * a.cos() - p[1] * a.sin();
    let y = p[0] * a.sin() + p[1] * a.cos();
    let z = p[2];
    [x, z * e.cos() - y * e.sin(), z * e.sin() + y * e.cos()]
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Colour of the drawn edges.
pub const EDGE: Rgb<u8> = Rgb([40, 40, 40]);
/// An edge is drawn where its two faces meet at more than this angle (a crease), and on the
/// outline; the flats between a cylinder's facets (7.5 degrees at 48 segments) are not.
const CREASE_DEG: f32 = 30.0;
/// How far behind the nearest surface an edge may lie and still be drawn, as a share of the
/// picture's depth range (the edge lies on the surface; this absorbs the rounding).
const EDGE_DEPTH_SHARE: f32 = 0.004;

/// One mesh of a picture and its colour (RGB, 0-255).
#[derive(Clone, Copy)]
pub struct Item<'a> {
    pub mesh: &'a TriMesh,
    pub colour: [f32; 3],
}

/// Renders `mesh` into a `width` x `height` picture, the part filling it with a margin.
pub fn render(mesh: &TriMesh, width: u32, height: u32) -> RgbImage {
    render_scene(&[Item { mesh, colour: PART }], width, height)
}

/// Renders several meshes into one picture, in one view and at one scale, the whole filling
/// it with a margin; each is shaded in its colour, and its creases and outline are drawn.
pub fn render_scene(items: &[Item], width: u32, height: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, BACKGROUND);
    let views: Vec<Vec<[f32; 3]>> =
        items.iter().map(|it| it.mesh.vertices.iter().map(|&v| to_view(v)).collect()).collect();
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for v in views.iter().flatten() {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    if lo[0] > hi[0] {
        return img;
    }
    let margin = 0.08;
    let scale = f32::min(
        width as f32 * (1.0 - 2.0 * margin) / (hi[0] - lo[0]).max(1e-6),
        height as f32 * (1.0 - 2.0 * margin) / (hi[1] - lo[1]).max(1e-6),
    );
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let screen =
        |v: [f32; 3]| [width as f32 / 2.0 + (v[0] - cx) * scale, height as f32 / 2.0 - (v[1] - cy) * scale, v[2]];
    let mut depth = vec![f32::MIN; (width * height) as usize];
    for (it, view) in items.iter().zip(&views) {
        for t in &it.mesh.triangles {
            fill_triangle(&mut img, &mut depth, t.map(|i| view[i as usize]), &screen, it.colour);
        }
    }
    let bias = EDGE_DEPTH_SHARE * (hi[2] - lo[2]).max(1e-6);
    for (it, view) in items.iter().zip(&views) {
        for [a, b] in drawn_edges(it.mesh, view) {
            draw_line(&mut img, &depth, screen(view[a]), screen(view[b]), bias);
        }
    }
    img
}

/// The light, towards the viewer's upper left.
fn light() -> [f32; 3] {
    let l = [-0.4f32, 0.6, 0.7];
    let n = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
    [l[0] / n, l[1] / n, l[2] / n]
}

/// Fills one triangle (view coordinates) with its flat shade where it is nearest.
fn fill_triangle(
    img: &mut RgbImage,
    depth: &mut [f32],
    [a, b, c]: [[f32; 3]; 3],
    screen: &impl Fn([f32; 3]) -> [f32; 3],
    base: [f32; 3],
) {
    let (width, height) = img.dimensions();
    let n = cross(sub(b, a), sub(c, a));
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len < 1e-12 || n[2] <= 0.0 {
        return; // degenerate, or facing away from the viewer
    }
    let l = light();
    let lambert = ((n[0] * l[0] + n[1] * l[1] + n[2] * l[2]) / len).max(0.0);
    let shade = 0.35 + 0.65 * lambert;
    let colour = Rgb(base.map(|c| (c * shade).min(255.0) as u8));
    let [sa, sb, sc] = [screen(a), screen(b), screen(c)];
    let x0 = sa[0].min(sb[0]).min(sc[0]).floor().max(0.0) as u32;
    let x1 = (sa[0].max(sb[0]).max(sc[0]).ceil() as u32).min(width - 1);
    let y0 = sa[1].min(sb[1]).min(sc[1]).floor().max(0.0) as u32;
    let y1 = (sa[1].max(sb[1]).max(sc[1]).ceil() as u32).min(height - 1);
    let area = (sb[0] - sa[0]) * (sc[1] - sa[1]) - (sb[1] - sa[1]) * (sc[0] - sa[0]);
    if area.abs() < 1e-9 {
        return;
    }
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let w0 = ((sb[0] - px) * (sc[1] - py) - (sb[1] - py) * (sc[0] - px)) / area;
            let w1 = ((sc[0] - px) * (sa[1] - py) - (sc[1] - py) * (sa[0] - px)) / area;
            let w2 = 1.0 - w0 - w1;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let z = w0 * sa[2] + w1 * sb[2] + w2 * sc[2];
            let i = (y * width + x) as usize;
            if z > depth[i] {
                depth[i] = z;
                img.put_pixel(x, y, colour);
            }
        }
    }
}

/// The edges to draw, as vertex index pairs: creases sharper than [`CREASE_DEG`], the
/// outline (one face towards the viewer, the other away) and open edges.
fn drawn_edges(mesh: &TriMesh, view: &[[f32; 3]]) -> Vec<[usize; 2]> {
    let normal = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| view[i as usize]);
        let n = cross(sub(b, a), sub(c, a));
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
        n.map(|v| v / len)
    };
    let mut faces: std::collections::HashMap<[usize; 2], Vec<usize>> = std::collections::HashMap::new();
    for (k, t) in mesh.triangles.iter().enumerate() {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let (a, b) = (a as usize, b as usize);
            faces.entry([a.min(b), a.max(b)]).or_default().push(k);
        }
    }
    let cos_crease = CREASE_DEG.to_radians().cos();
    let mut edges: Vec<[usize; 2]> = faces
        .into_iter()
        .filter(|(_, f)| match f.as_slice() {
            [p, q] => {
                let (n, m) = (normal(&mesh.triangles[*p]), normal(&mesh.triangles[*q]));
                n[0] * m[0] + n[1] * m[1] + n[2] * m[2] < cos_crease || (n[2] > 0.0) != (m[2] > 0.0)
            }
            _ => true,
        })
        .map(|(e, _)| e)
        .collect();
    edges.sort_unstable(); // the same picture every time
    edges
}

/// Draws a line between two screen points where it is not hidden behind a nearer surface.
fn draw_line(img: &mut RgbImage, depth: &[f32], a: [f32; 3], b: [f32; 3], bias: f32) {
    let (width, height) = img.dimensions();
    let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let t = k as f32 / steps as f32;
        let [x, y, z] = [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t);
        if x < 0.0 || y < 0.0 || x >= width as f32 || y >= height as f32 {
            continue;
        }
        let (px, py) = (x as u32, y as u32);
        if z + bias >= depth[(py * width + px) as usize] {
            img.put_pixel(px, py, EDGE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed axis-aligned box, triangles counter-clockwise seen from outside.
    fn cuboid(s: [f32; 3]) -> TriMesh {
        let v = |x: f32, y: f32, z: f32| [x * s[0], y * s[1], z * s[2]];
        let vertices = vec![
            v(0., 0., 0.),
            v(1., 0., 0.),
            v(1., 1., 0.),
            v(0., 1., 0.),
            v(0., 0., 1.),
            v(1., 0., 1.),
            v(1., 1., 1.),
            v(0., 1., 1.),
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ];
        TriMesh { vertices, triangles }
    }

    #[test]
    fn a_box_fills_the_middle_and_leaves_the_corners() {
        let img = render(&cuboid([10.0, 10.0, 10.0]), 200, 150);
        assert_ne!(*img.get_pixel(100, 75), BACKGROUND);
        assert_eq!(*img.get_pixel(1, 1), BACKGROUND);
        assert_eq!(*img.get_pixel(198, 148), BACKGROUND);
        // Three faces are seen, with three different shades.
        let mut shades: Vec<Rgb<u8>> = img.pixels().copied().filter(|p| *p != BACKGROUND && *p != EDGE).collect();
        shades.sort_by_key(|p| p.0);
        shades.dedup();
        assert_eq!(shades.len(), 3, "{shades:?}");
    }

    #[test]
    fn creases_and_the_outline_are_drawn_and_hidden_edges_are_not() {
        let cube = cuboid([10.0, 10.0, 10.0]);
        let img = render(&cube, 200, 150);
        let edge_pixels = img.pixels().filter(|p| **p == EDGE).count();
        // Nine edges seen, each some 40-90 pixels long; the faces' diagonals are not drawn.
        assert!((300..1200).contains(&edge_pixels), "{edge_pixels}");
        assert_ne!(*img.get_pixel(100, 75), EDGE);
        // A small cube behind a big one (along the view direction) leaves no trace: its edges
        // are hidden too.
        let (a, e) = (AZIMUTH_DEG.to_radians(), ELEVATION_DEG.to_radians());
        let d = [a.sin() * e.cos(), a.cos() * e.cos(), e.sin()];
        assert!((to_view(d)[2] - 1.0).abs() < 1e-6, "towards the viewer");
        let at = d.map(|v| 80.0 * v as f64 - 50.0);
        let wall = cuboid([100.0; 3]).translated(at);
        let small = cuboid([5.0; 3]).translated([-2.5; 3]);
        let grey = [90.0, 90.0, 90.0];
        let alone = render_scene(&[Item { mesh: &wall, colour: PART }], 300, 300);
        let both = render_scene(&[Item { mesh: &wall, colour: PART }, Item { mesh: &small, colour: grey }], 300, 300);
        assert!(alone == both, "the hidden cube shows");
        assert!(render(&small, 100, 100).pixels().any(|p| *p == EDGE));
    }

    #[test]
    fn a_flat_plate_looks_wider_than_tall() {
        let img = render(&cuboid([60.0, 60.0, 3.0]), 300, 300);
        let filled: Vec<(u32, u32)> =
            img.enumerate_pixels().filter(|(_, _, p)| **p != BACKGROUND).map(|(x, y, _)| (x, y)).collect();
        let (w, h) = (
            filled.iter().map(|p| p.0).max().unwrap() - filled.iter().map(|p| p.0).min().unwrap(),
            filled.iter().map(|p| p.1).max().unwrap() - filled.iter().map(|p| p.1).min().unwrap(),
        );
        assert!(w > h, "{w} x {h}");
    }
}
