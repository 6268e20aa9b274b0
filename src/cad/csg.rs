//! A part as a tree of primitives and booleans, so that one description gives both outputs:
//! a triangle mesh from manifold-rs (STL, 3MF and the fit checks, [`Csg::manifold`]) and an
//! exact boundary representation from truck (STEP, [`super::step`]).
//!
//! The primitives are the few a printed part here is made of: cuboids, cylinders along x or z,
//! the gussets' triangular prisms and the saddle's sphere.

use manifold_rs::Manifold;

use super::layout::Aabb;

/// Facets on a full circle in the mesh (the STEP file has exact circles).
const SEGMENTS: u32 = 48;
/// Segments around a sphere in the mesh: a 105 mm sphere's facets stay within 0.02 mm of it.
pub const SPHERE_SEGMENTS: u32 = 160;

/// A solid.
#[derive(Clone, Debug, PartialEq)]
pub enum Csg {
    Cuboid(Aabb),
    /// Diameter `d` along z from `z0` to `z1`, centred on `(x, y)`.
    CylZ {
        x: f64,
        y: f64,
        z0: f64,
        z1: f64,
        d: f64,
    },
    /// Diameter `d` along x from `x0` to `x1`, centred on `(y, z)`.
    CylX {
        y: f64,
        z: f64,
        x0: f64,
        x1: f64,
        d: f64,
    },
    /// The triangle `(x, z)` of the x-z plane, swept along y from `y0` to `y1`.
    PrismY {
        triangle: [[f64; 2]; 3],
        y0: f64,
        y1: f64,
    },
    Sphere {
        centre: [f64; 3],
        radius: f64,
    },
    /// Every member; an empty union is empty.
    Union(Vec<Csg>),
    /// The first less the second.
    Difference(Box<Csg>, Box<Csg>),
    /// The solid turned by `degrees` about the x axis (right hand), then moved by `offset`.
    TurnX {
        solid: Box<Csg>,
        degrees: f64,
        offset: [f64; 3],
    },
}

impl Csg {
    pub fn cyl_z(x: f64, y: f64, z0: f64, z1: f64, d: f64) -> Csg {
        Csg::CylZ { x, y, z0, z1, d }
    }

    pub fn cyl_x(y: f64, z: f64, x0: f64, x1: f64, d: f64) -> Csg {
        Csg::CylX { y, z, x0, x1, d }
    }

    pub fn union(parts: impl IntoIterator<Item = Csg>) -> Csg {
        Csg::Union(parts.into_iter().collect())
    }

    /// `self` less `other`.
    pub fn minus(self, other: Csg) -> Csg {
        Csg::Difference(Box::new(self), Box::new(other))
    }

    pub fn turn_x(self, degrees: f64, offset: [f64; 3]) -> Csg {
        Csg::TurnX { solid: Box::new(self), degrees, offset }
    }

    /// The solid as a manifold-rs mesh.
    pub fn manifold(&self) -> Manifold {
        match self {
            Csg::Cuboid(b) => {
                let s = b.size();
                Manifold::cube(s[0], s[1], s[2]).translate(b.min[0], b.min[1], b.min[2])
            }
            Csg::CylZ { x, y, z0, z1, d } => {
                Manifold::cylinder(d / 2.0, d / 2.0, z1 - z0, SEGMENTS).translate(*x, *y, *z0)
            }
            Csg::CylX { y, z, x0, x1, d } => {
                Manifold::cylinder(d / 2.0, d / 2.0, x1 - x0, SEGMENTS).rotate(0.0, 90.0, 0.0).translate(*x0, *y, *z)
            }
            Csg::PrismY { triangle, y0, y1 } => {
                let flat: Vec<f64> = triangle.iter().flatten().copied().collect();
                // In the x-y plane, extruded along z; turning +90 deg about x makes z into -y.
                Manifold::extrude(&[flat.as_slice()], y1 - y0, 0, 0.0, 1.0, 1.0)
                    .rotate(90.0, 0.0, 0.0)
                    .translate(0.0, *y1, 0.0)
            }
            Csg::Sphere { centre: [x, y, z], radius } => {
                Manifold::sphere(*radius, SPHERE_SEGMENTS).translate(*x, *y, *z)
            }
            Csg::Union(parts) => parts.iter().fold(Manifold::empty(), |acc, p| acc.union(&p.manifold())),
            Csg::Difference(a, b) => a.manifold().difference(&b.manifold()),
            Csg::TurnX { solid, degrees, offset: [x, y, z] } => {
                solid.manifold().rotate(*degrees, 0.0, 0.0).translate(*x, *y, *z)
            }
        }
    }
}

/// A solid cuboid filling `b`, as a mesh.
pub fn cuboid(b: &Aabb) -> Manifold {
    Csg::Cuboid(*b).manifold()
}

/// A cylinder along z, as a mesh (see [`Csg::CylZ`]).
pub fn cyl_z(x: f64, y: f64, z0: f64, z1: f64, d: f64) -> Manifold {
    Csg::cyl_z(x, y, z0, z1, d).manifold()
}

/// The union of meshes.
pub fn union_all(parts: impl IntoIterator<Item = Manifold>) -> Manifold {
    parts.into_iter().fold(Manifold::empty(), |acc, p| acc.union(&p))
}
